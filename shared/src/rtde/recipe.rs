//! A recipe: the fields of one output or input set-up, in order, with the types the controller
//! answered. Data packages are packed and read against it.

use super::{RtdeError, RtdeType, Value, IN_USE, NOT_FOUND};

/// One set-up's fields.
#[derive(Debug, Clone, PartialEq)]
pub struct Recipe {
    /// The id the controller gave it (1..=255).
    pub id: u8,
    /// Field names and types, in packing order.
    pub fields: Vec<(String, RtdeType)>,
}

impl Recipe {
    /// The recipe a controller's answer describes: `names` as asked, `types` as answered.
    /// `NOT_FOUND` and `IN_USE` are errors naming the first such field.
    pub fn from_answer(id: u8, names: &[String], types: &[String]) -> Result<Recipe, RtdeError> {
        if names.len() != types.len() {
            return Err(RtdeError::CountMismatch {
                asked: names.len(),
                answered: types.len(),
            });
        }
        let mut fields = Vec::with_capacity(names.len());
        for (n, t) in names.iter().zip(types) {
            let ty = match t.as_str() {
                NOT_FOUND => return Err(RtdeError::NotFound { field: n.clone() }),
                IN_USE => return Err(RtdeError::InUse { field: n.clone() }),
                other => RtdeType::from_name(other).ok_or_else(|| RtdeError::UnknownTypeName {
                    field: n.clone(),
                    ty: other.to_owned(),
                })?,
            };
            fields.push((n.clone(), ty));
        }
        if id == 0 {
            return Err(RtdeError::Refused);
        }
        Ok(Recipe { id, fields })
    }

    /// Bytes one data package of this recipe carries after the recipe id.
    pub fn payload_len(&self) -> usize {
        self.fields.iter().map(|(_, t)| t.size()).sum()
    }

    /// Where field `name` sits.
    pub fn index(&self, name: &str) -> Option<usize> {
        self.fields.iter().position(|(n, _)| n == name)
    }

    /// Reads a data package's values into `out` (cleared first; no allocation once `out` has
    /// the capacity).
    pub fn unpack_into(&self, payload: &[u8], out: &mut Vec<Value>) -> Result<(), RtdeError> {
        if payload.len() != self.payload_len() {
            return Err(RtdeError::WrongLength {
                recipe: self.id,
                expected: self.payload_len(),
                got: payload.len(),
            });
        }
        out.clear();
        let mut at = 0;
        for &(_, ty) in &self.fields {
            let (v, n) = Value::unpack(ty, &payload[at..])?;
            out.push(v);
            at += n;
        }
        Ok(())
    }

    /// Packs `values` (one per field, in order) after the recipe id.
    pub fn pack(&self, values: &[Value], out: &mut Vec<u8>) -> Result<(), RtdeError> {
        if values.len() != self.fields.len() {
            return Err(RtdeError::CountMismatch {
                asked: self.fields.len(),
                answered: values.len(),
            });
        }
        for ((name, ty), v) in self.fields.iter().zip(values) {
            if v.ty() != *ty {
                return Err(RtdeError::WrongType {
                    field: name.clone(),
                    expected: ty.name(),
                    got: v.ty().name(),
                });
            }
            v.pack(out);
        }
        Ok(())
    }
}
