//! `Raster`: a plain float image (row 0 at the top, channels interleaved), the
//! data that flows from the accumulation stage to `output`.

/// 1 (gray), 3 (RGB) or 4 (RGBA) interleaved float channels.
#[derive(Clone, Debug, PartialEq)]
pub struct Raster {
    pub width: u32,
    pub height: u32,
    pub channels: u32,
    pub data: Vec<f32>,
}

impl Raster {
    pub fn new(width: u32, height: u32, channels: u32) -> Raster {
        Raster { width, height, channels, data: vec![0.0; width as usize * height as usize * channels as usize] }
    }

    /// Checks that the sizes agree: `channels` in {1, 3, 4}, data length right.
    pub fn check(&self) -> Result<(), String> {
        if !matches!(self.channels, 1 | 3 | 4) {
            return Err(format!("{} channels (1, 3 or 4 supported)", self.channels));
        }
        if self.width == 0 || self.height == 0 {
            return Err(format!("empty image {}x{}", self.width, self.height));
        }
        let want = self.width as usize * self.height as usize * self.channels as usize;
        if self.data.len() != want {
            return Err(format!(
                "{} values for a {}x{}x{} image",
                self.data.len(),
                self.width,
                self.height,
                self.channels
            ));
        }
        Ok(())
    }

    pub fn pixel_count(&self) -> usize {
        self.width as usize * self.height as usize
    }

    /// Value of channel `c` at pixel (x, y).
    pub fn at(&self, x: u32, y: u32, c: u32) -> f32 {
        self.data[((y * self.width + x) * self.channels + c) as usize]
    }

    /// Keeps the first `channels` channels of each pixel of an RGBA raster (or
    /// averages RGB to gray when asked for 1 channel of a 3/4-channel one).
    pub fn with_channels(&self, channels: u32) -> Raster {
        if channels == self.channels {
            return self.clone();
        }
        let src = self.channels as usize;
        let data = self
            .data
            .chunks_exact(src)
            .flat_map(|p| -> Vec<f32> {
                match channels {
                    1 if src >= 3 => vec![(p[0] + p[1] + p[2]) / 3.0],
                    1 => vec![p[0]],
                    3 if src == 1 => vec![p[0]; 3],
                    4 if src == 1 => vec![p[0], p[0], p[0], 1.0],
                    4 if src == 3 => vec![p[0], p[1], p[2], 1.0],
                    n => p[..n as usize].to_vec(),
                }
            })
            .collect();
        Raster { width: self.width, height: self.height, channels, data }
    }
}
