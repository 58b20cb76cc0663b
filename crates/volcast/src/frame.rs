//! A rendered image: premultiplied RGBA in f32, row 0 at the top.

/// A background colour by name or `#rrggbb`: `Some(None)` for `transparent` / `none`,
/// `Some(Some(rgb))` for black, white, gray/grey or a hex colour, `None` when the text is
/// neither (callers then try their own forms, such as an `r,g,b` triple).
pub fn parse_color_name(s: &str) -> Option<Option<[f32; 3]>> {
    match s.to_ascii_lowercase().as_str() {
        "transparent" | "none" => return Some(None),
        "black" => return Some(Some([0.0, 0.0, 0.0])),
        "white" => return Some(Some([1.0, 1.0, 1.0])),
        "gray" | "grey" => return Some(Some([0.5, 0.5, 0.5])),
        _ => {}
    }
    let hex = s.strip_prefix('#').filter(|h| h.len() == 6)?;
    let v = u32::from_str_radix(hex, 16).ok()?;
    let c = |shift: u32| ((v >> shift) & 0xff) as f32 / 255.0;
    Some(Some([c(16), c(8), c(0)]))
}

#[derive(Debug, Clone, PartialEq)]
pub struct Frame {
    width: u32,
    height: u32,
    pixels: Vec<[f32; 4]>,
}

impl Frame {
    /// A transparent frame.
    pub fn new(width: u32, height: u32) -> Frame {
        Frame {
            width,
            height,
            pixels: vec![[0.0; 4]; width as usize * height as usize],
        }
    }

    pub fn width(&self) -> u32 {
        self.width
    }
    pub fn height(&self) -> u32 {
        self.height
    }
    pub fn pixels(&self) -> &[[f32; 4]] {
        &self.pixels
    }
    pub fn pixels_mut(&mut self) -> &mut [[f32; 4]] {
        &mut self.pixels
    }

    #[inline]
    pub fn get(&self, x: u32, y: u32) -> [f32; 4] {
        self.pixels[(y * self.width + x) as usize]
    }

    #[inline]
    pub fn set(&mut self, x: u32, y: u32, rgba: [f32; 4]) {
        self.pixels[(y * self.width + x) as usize] = rgba;
    }

    /// 8-bit RGBA: over an opaque background colour, or, with `None`, straight colour with
    /// the frame's own opacity (a transparent background).
    pub fn to_rgba8(&self, background: Option<[f32; 3]>) -> Vec<u8> {
        let q = |v: f32| (v.clamp(0.0, 1.0) * 255.0).round() as u8;
        let mut out = Vec::with_capacity(self.pixels.len() * 4);
        for p in &self.pixels {
            match background {
                Some(bg) => {
                    let t = 1.0 - p[3].clamp(0.0, 1.0);
                    out.extend_from_slice(&[
                        q(p[0] + t * bg[0]),
                        q(p[1] + t * bg[1]),
                        q(p[2] + t * bg[2]),
                        255,
                    ]);
                }
                None => {
                    let a = p[3].clamp(0.0, 1.0);
                    let un = |c: f32| if a > 0.0 { c / a } else { 0.0 };
                    out.extend_from_slice(&[q(un(p[0])), q(un(p[1])), q(un(p[2])), q(a)]);
                }
            }
        }
        out
    }

    /// Largest difference of any channel between two frames of the same size, after both
    /// are composited over `background` and quantised to 8 bits (in 1/255 units).
    pub fn max_channel_difference_8bit(&self, other: &Frame, background: [f32; 3]) -> u8 {
        assert_eq!((self.width, self.height), (other.width, other.height));
        let a = self.to_rgba8(Some(background));
        let b = other.to_rgba8(Some(background));
        a.iter()
            .zip(&b)
            .map(|(x, y)| x.abs_diff(*y))
            .max()
            .unwrap_or(0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn colour_names_and_hex() {
        assert_eq!(parse_color_name("Transparent"), Some(None));
        assert_eq!(parse_color_name("white"), Some(Some([1.0; 3])));
        assert_eq!(
            parse_color_name("#ff0080"),
            Some(Some([1.0, 0.0, 128.0 / 255.0]))
        );
        assert_eq!(parse_color_name("#ff00"), None);
        assert_eq!(parse_color_name("0,0,1"), None);
    }

    #[test]
    fn composites_over_background() {
        let mut f = Frame::new(1, 1);
        f.set(0, 0, [0.5, 0.0, 0.0, 0.5]);
        assert_eq!(f.to_rgba8(Some([0.0, 0.0, 1.0])), vec![128, 0, 128, 255]);
        assert_eq!(f.to_rgba8(None), vec![255, 0, 0, 128]);
    }
}
