//! `train-base`'s flags and a run with progress bars (feature `cli`), for
//! `agile-station train-base`.

use super::{train_base, write_model, BaseError, BaseSettings, Progress};
use agile_sim::workpiece::Family;
use indicatif::{ProgressBar, ProgressStyle};
use std::path::PathBuf;

/// Arguments of `train-base`.
#[derive(clap::Args)]
pub struct Args {
    /// Where to write the model; the manifest goes beside it as `<stem>.json`.
    #[arg(long, default_value = "models/anchor-base.onnx")]
    pub out: PathBuf,
    /// Training frames to render (from training parts only).
    #[arg(long, default_value_t = 6000)]
    pub frames: usize,
    /// Validation frames (training parts, unseen poses and looks).
    #[arg(long, default_value_t = 300)]
    pub val_frames: usize,
    /// Passes over the training frames.
    #[arg(long, default_value_t = 12)]
    pub epochs: usize,
    /// Batch size.
    #[arg(long, default_value_t = 16)]
    pub batch: usize,
    /// Learning rate.
    #[arg(long, default_value_t = 2e-3)]
    pub lr: f64,
    /// Seed of the training data.
    #[arg(long, default_value_t = 1)]
    pub data_seed: u64,
    /// Seed of initialisation and shuffling.
    #[arg(long, default_value_t = 7)]
    pub seed: u64,
    /// Render threads.
    #[arg(long, default_value_t = 2)]
    pub threads: usize,
    /// Encoder widths at strides 2, 4, 8 (comma-separated).
    #[arg(long, value_delimiter = ',', default_values_t = [8usize, 16, 32])]
    pub widths: Vec<usize>,
    /// Decoder head width.
    #[arg(long, default_value_t = 8)]
    pub head: usize,
    /// Continue training from this exported model (its network widths win over --widths/--head).
    #[arg(long)]
    pub init: Option<PathBuf>,
    /// Model version to write into the manifest.
    #[arg(long, default_value = "anchor-base-1")]
    pub version: String,
    /// Train only the face head (Front/Back logits from the whole frame) of the --init model,
    /// adding one when it has none (one it has goes on training); its heatmaps are left exactly
    /// as they are.
    #[arg(long, requires = "init")]
    pub face_only: bool,
    /// Face head widths at strides 2, 4, 8 when one is added (comma-separated).
    #[arg(long, value_delimiter = ',', default_values_t = [12usize, 24, 48])]
    pub face_widths: Vec<usize>,
    /// With --face-only: mirror each training frame at random, left–right and/or top–bottom
    /// (Front/Back does not change under a mirror).
    #[arg(long, requires = "face_only")]
    pub face_mirror: bool,
    /// Also train on every part of this many more procedurally generated catalogs (catalog
    /// seeds 128, 129, ...; DID-127-sim is seed 127): new parts of the same families, none of
    /// them DID-127-sim's held-out parts, so the network sees more shapes than 102.
    #[arg(long, default_value_t = 0)]
    pub extra_catalogs: u64,
    /// Leave every part of these families out of training (comma-separated, as part files
    /// spell them: `ring`, `phone_case`, `l_bracket`), in DID-127-sim and the extra catalogs:
    /// a base for which they are new parts. Recorded in the manifest; adapting from it
    /// rehearses without them too.
    #[arg(long, value_delimiter = ',')]
    pub exclude_family: Vec<Family>,
}

impl Args {
    /// The settings these flags say.
    pub fn settings(&self) -> Result<BaseSettings, BaseError> {
        // clap's `num_args = 3` counted a comma-separated list as one value and refused it: the
        // count is checked here, before minutes of rendering.
        let three = |flag: &'static str, w: &[usize]| match w {
            &[a, b, c] => Ok([a, b, c]),
            _ => Err(BaseError::Setting {
                flag,
                message: format!("{w:?}: three widths expected, at strides 2, 4 and 8"),
            }),
        };
        Ok(BaseSettings {
            frames: self.frames,
            val_frames: self.val_frames,
            epochs: self.epochs,
            batch: self.batch,
            lr: self.lr,
            data_seed: self.data_seed,
            seed: self.seed,
            threads: self.threads,
            widths: three("--widths", &self.widths)?,
            head: self.head,
            init: self.init.clone(),
            version: self.version.clone(),
            face_only: self.face_only,
            face_widths: three("--face-widths", &self.face_widths)?,
            face_mirror: self.face_mirror,
            extra_catalogs: self.extra_catalogs,
            exclude_family: self.exclude_family.clone(),
        })
    }
}

/// Progress on the terminal: one bar per stage, epoch lines above it.
struct Bars(Option<ProgressBar>);

impl Progress for Bars {
    fn stage(&mut self, what: &str, len: usize) {
        let pb = ProgressBar::new(len as u64);
        pb.set_style(
            ProgressStyle::with_template(
                "{msg:>10} [{bar:40}] {pos}/{len} {elapsed_precise} eta {eta}",
            )
            .unwrap_or_else(|_| ProgressStyle::default_bar())
            .progress_chars("=> "),
        );
        pb.set_message(what.to_owned());
        self.0 = Some(pb);
    }

    fn step(&mut self, loss: Option<f64>) {
        if let Some(pb) = &self.0 {
            pb.inc(1);
            if let Some(l) = loss {
                pb.set_message(format!("loss {l:.3}"));
            }
        }
    }

    fn line(&mut self, line: String) {
        match &self.0 {
            // A hidden bar (no terminal) would swallow the line.
            Some(pb) if !pb.is_hidden() => pb.println(line),
            _ => eprintln!("{line}"),
        }
    }

    fn finish_stage(&mut self) {
        if let Some(pb) = self.0.take() {
            pb.finish();
        }
    }
}

/// Trains as the flags say and writes the model and its manifest; prints what it wrote.
pub fn run(a: &Args) -> Result<(), BaseError> {
    let s = a.settings()?;
    let trained = train_base(&s, &mut Bars(None))?;
    let (manifest, size) = write_model(&s, &trained, &a.out)?;
    println!(
        "wrote {} ({size} bytes, sha256 {}) and {}",
        a.out.display(),
        manifest.sha256,
        a.out.with_extension("json").display()
    );
    Ok(())
}
