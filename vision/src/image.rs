//! Image buffers, PNG encoding and the annotation drawing used by the showcase.

use std::path::Path;

/// Why an image could not be written or read.
#[derive(Debug, thiserror::Error)]
pub enum ImageError {
    /// File system error.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: String,
        /// OS error.
        #[source]
        source: std::io::Error,
    },
    /// PNG encoder or decoder error.
    #[error("{path}: PNG: {message}")]
    Png {
        /// The file.
        path: String,
        /// What the codec said.
        message: String,
    },
}

/// 8-bit RGB image, row-major.
#[derive(Debug, Clone, PartialEq)]
pub struct RgbImage {
    /// Width (px).
    pub width: u32,
    /// Height (px).
    pub height: u32,
    /// `width·height·3` bytes.
    pub data: Vec<u8>,
}

/// 16-bit depth image in camera depth units (0 = no depth), row-major.
#[derive(Debug, Clone, PartialEq)]
pub struct DepthImage {
    /// Width (px).
    pub width: u32,
    /// Height (px).
    pub height: u32,
    /// `width·height` samples.
    pub data: Vec<u16>,
}

impl RgbImage {
    /// A black image.
    pub fn new(width: u32, height: u32) -> Self {
        Self {
            width,
            height,
            data: vec![0; width as usize * height as usize * 3],
        }
    }

    /// Sets a pixel, ignoring coordinates outside the image.
    pub fn put(&mut self, x: i64, y: i64, rgb: [u8; 3]) {
        if x >= 0 && y >= 0 && x < i64::from(self.width) && y < i64::from(self.height) {
            let i = (y as usize * self.width as usize + x as usize) * 3;
            self.data[i..i + 3].copy_from_slice(&rgb);
        }
    }

    /// Reads a pixel.
    pub fn get(&self, x: u32, y: u32) -> [u8; 3] {
        let i = (y as usize * self.width as usize + x as usize) * 3;
        [self.data[i], self.data[i + 1], self.data[i + 2]]
    }

    /// Draws a cross of half-size `r` px, two pixels thick.
    pub fn cross(&mut self, cx: f64, cy: f64, r: i64, rgb: [u8; 3]) {
        let (x, y) = (cx.round() as i64, cy.round() as i64);
        for d in -r..=r {
            for t in 0..2 {
                self.put(x + d, y + t, rgb);
                self.put(x + t, y + d, rgb);
            }
        }
    }

    /// Draws a circle outline of radius `r` px.
    pub fn ring(&mut self, cx: f64, cy: f64, r: f64, rgb: [u8; 3]) {
        let steps = (r * 8.0).max(16.0) as usize;
        for i in 0..steps {
            let a = std::f64::consts::TAU * i as f64 / steps as f64;
            for dr in [0.0, 1.0] {
                self.put(
                    (cx + (r + dr) * a.cos()).round() as i64,
                    (cy + (r + dr) * a.sin()).round() as i64,
                    rgb,
                );
            }
        }
    }

    /// Draws a line segment.
    pub fn line(&mut self, x0: f64, y0: f64, x1: f64, y1: f64, rgb: [u8; 3]) {
        let n = ((x1 - x0).abs().max((y1 - y0).abs()) as usize).max(1);
        for i in 0..=n {
            let t = i as f64 / n as f64;
            self.put(
                (x0 + t * (x1 - x0)).round() as i64,
                (y0 + t * (y1 - y0)).round() as i64,
                rgb,
            );
        }
    }

    /// Writes an 8-bit RGB PNG.
    pub fn save_png(&self, path: &Path) -> Result<(), ImageError> {
        write_png(
            path,
            self.width,
            self.height,
            png::ColorType::Rgb,
            png::BitDepth::Eight,
            &self.data,
        )
    }
}

impl DepthImage {
    /// Writes a 16-bit grayscale PNG (big-endian samples, as PNG requires), the format RealSense
    /// tools use for depth.
    pub fn save_png(&self, path: &Path) -> Result<(), ImageError> {
        let bytes: Vec<u8> = self.data.iter().flat_map(|d| d.to_be_bytes()).collect();
        write_png(
            path,
            self.width,
            self.height,
            png::ColorType::Grayscale,
            png::BitDepth::Sixteen,
            &bytes,
        )
    }

    /// The image as a 16-bit grayscale PNG file's bytes (what the edge publishes as a depth
    /// frame).
    pub fn to_png_bytes(&self) -> Result<Vec<u8>, ImageError> {
        let bytes: Vec<u8> = self.data.iter().flat_map(|d| d.to_be_bytes()).collect();
        encode_png(
            "depth frame",
            self.width,
            self.height,
            png::ColorType::Grayscale,
            png::BitDepth::Sixteen,
            &bytes,
        )
    }

    /// Reads a 16-bit grayscale PNG.
    pub fn load_png(path: &Path) -> Result<Self, ImageError> {
        let p = path.display().to_string();
        let file = std::fs::read(path).map_err(|source| ImageError::Io {
            path: p.clone(),
            source,
        })?;
        Self::from_png_bytes(&p, &file)
    }

    /// Reads a 16-bit grayscale PNG from its bytes (`what` names it in errors).
    pub fn from_png_bytes(what: &str, bytes: &[u8]) -> Result<Self, ImageError> {
        let path = Path::new(what);
        let (info, buf) = decode_png(what, bytes)?;
        if info.color_type != png::ColorType::Grayscale || info.bit_depth != png::BitDepth::Sixteen
        {
            return Err(ImageError::Png {
                path: path.display().to_string(),
                message: format!(
                    "expected 16-bit grayscale depth, got {:?} {:?}",
                    info.color_type, info.bit_depth
                ),
            });
        }
        let data = buf
            .chunks_exact(2)
            .map(|c| u16::from_be_bytes([c[0], c[1]]))
            .collect();
        Ok(Self {
            width: info.width,
            height: info.height,
            data,
        })
    }

    /// A false-colour view for people: near is warm, far is cool, no depth is black.
    pub fn visualize(&self, near: u16, far: u16) -> RgbImage {
        let mut out = RgbImage::new(self.width, self.height);
        let span = f64::from(far.saturating_sub(near).max(1));
        for (i, &d) in self.data.iter().enumerate() {
            let rgb = if d == 0 {
                [0, 0, 0]
            } else {
                let t = (f64::from(d.clamp(near, far) - near) / span).clamp(0.0, 1.0);
                turbo(1.0 - t)
            };
            out.data[i * 3..i * 3 + 3].copy_from_slice(&rgb);
        }
        out
    }
}

impl RgbImage {
    /// Reads an 8-bit RGB PNG.
    pub fn load_png(path: &Path) -> Result<Self, ImageError> {
        let (info, buf) = read_png(path)?;
        if info.color_type != png::ColorType::Rgb || info.bit_depth != png::BitDepth::Eight {
            return Err(ImageError::Png {
                path: path.display().to_string(),
                message: format!(
                    "expected 8-bit RGB, got {:?} {:?}",
                    info.color_type, info.bit_depth
                ),
            });
        }
        Ok(Self {
            width: info.width,
            height: info.height,
            data: buf,
        })
    }
}

/// A compact approximation of the Turbo colormap.
fn turbo(t: f64) -> [u8; 3] {
    let r = 0.1357 + t * (4.5974 - t * (42.3277 - t * (130.5887 - t * (150.5666 - t * 58.1375))));
    let g = 0.0914 + t * (2.1856 + t * (4.8052 - t * (14.0195 - t * (4.2109 + t * 2.7747))));
    let b = 0.1067 + t * (12.5925 - t * (60.1097 - t * (109.0745 - t * (88.5066 - t * 26.8183))));
    [r, g, b].map(|v| (v.clamp(0.0, 1.0) * 255.0) as u8)
}

fn write_png(
    path: &Path,
    width: u32,
    height: u32,
    color: png::ColorType,
    depth: png::BitDepth,
    data: &[u8],
) -> Result<(), ImageError> {
    let p = path.display().to_string();
    // Encoded in memory and written in one call, so that a full disk is an error here rather
    // than lost in a buffered writer's drop.
    let bytes = encode_png(&p, width, height, color, depth, data)?;
    std::fs::write(path, &bytes).map_err(|source| ImageError::Io { path: p, source })
}

fn encode_png(
    what: &str,
    width: u32,
    height: u32,
    color: png::ColorType,
    depth: png::BitDepth,
    data: &[u8],
) -> Result<Vec<u8>, ImageError> {
    let png_err = |e: png::EncodingError| ImageError::Png {
        path: what.to_string(),
        message: e.to_string(),
    };
    // `finish` writes IEND and nothing else: turning the writer into a stream writer after
    // the image data (as this once did) appended empty APNG `fdAT` chunks that strict readers
    // (Pillow, CVAT's) refuse.
    let mut bytes = Vec::with_capacity(data.len() / 2 + 1024);
    let mut enc = png::Encoder::new(&mut bytes, width, height);
    enc.set_color(color);
    enc.set_depth(depth);
    let mut writer = enc.write_header().map_err(png_err)?;
    writer.write_image_data(data).map_err(png_err)?;
    writer.finish().map_err(png_err)?;
    Ok(bytes)
}

fn read_png(path: &Path) -> Result<(png::OutputInfo, Vec<u8>), ImageError> {
    let p = path.display().to_string();
    let file = std::fs::read(path).map_err(|source| ImageError::Io {
        path: p.clone(),
        source,
    })?;
    decode_png(&p, &file)
}

fn decode_png(what: &str, bytes: &[u8]) -> Result<(png::OutputInfo, Vec<u8>), ImageError> {
    let png_err = |message: String| ImageError::Png {
        path: what.to_string(),
        message,
    };
    let mut dec = png::Decoder::new(std::io::Cursor::new(bytes));
    dec.set_transformations(png::Transformations::IDENTITY);
    let mut reader = dec.read_info().map_err(|e| png_err(e.to_string()))?;
    let mut buf = vec![0; reader.output_buffer_size()];
    let info = reader
        .next_frame(&mut buf)
        .map_err(|e| png_err(e.to_string()))?;
    buf.truncate(info.buffer_size());
    Ok((info, buf))
}
