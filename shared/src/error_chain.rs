//! An error and its causes as the one line a person reads: `outer: inner: …`, each cause once.
//!
//! Many of our errors say their cause in their own message (`the base model: not an ONNX
//! model: …`) and expose it as their `source` too, so that a caller can reach it; printing the
//! chain as anyhow's `{:#}` does then says every cause two or three times. [`one_line`] leaves
//! out a cause whose message what was printed before it already ends with.

use std::error::Error;

/// `e` and its causes, outermost first, joined by `": "`, without repeating a cause that the
/// text before it already ends with.
pub fn one_line(e: &(dyn Error + 'static)) -> String {
    let mut out = e.to_string();
    let mut cause = e.source();
    while let Some(c) = cause {
        let m = c.to_string();
        if !m.is_empty() && !out.ends_with(&m) {
            out.push_str(": ");
            out.push_str(&m);
        }
        cause = c.source();
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(Debug, thiserror::Error)]
    #[error("file gone")]
    struct Io;

    #[derive(Debug, thiserror::Error)]
    enum Import {
        #[error("not an ONNX model: {0}")]
        Decode(#[from] Io),
    }

    #[derive(Debug, thiserror::Error)]
    enum Adapt {
        #[error("the base model: {0}")]
        Import(#[from] Import),
        #[error("the base model")]
        Quiet(#[source] Import),
    }

    #[test]
    fn a_cause_the_message_already_says_is_not_repeated() {
        let e = Adapt::Import(Import::Decode(Io));
        assert_eq!(one_line(&e), "the base model: not an ONNX model: file gone");
    }

    #[test]
    fn a_cause_the_message_leaves_out_is_added() {
        let e = Adapt::Quiet(Import::Decode(Io));
        assert_eq!(one_line(&e), "the base model: not an ONNX model: file gone");
        assert_eq!(one_line(&Io), "file gone");
    }

    #[test]
    fn anyhow_context_and_a_library_error_read_once() {
        let e = anyhow::Error::from(Adapt::Import(Import::Decode(Io))).context("adapting part-a");
        assert_eq!(
            format!("{e:#}"),
            "adapting part-a: the base model: not an ONNX model: file gone: not an ONNX model: \
             file gone: file gone",
            "what anyhow alone prints"
        );
        assert_eq!(
            one_line(e.as_ref()),
            "adapting part-a: the base model: not an ONNX model: file gone"
        );
    }
}
