//! Frame encoding: JPEG for previews, PNG (or JPEG when PNG would be much larger) for
//! full-quality frames, PNG always for saving.

use crate::protocol::{FormatChoice, Quality};
use crate::ServerError;

/// JPEG quality of previews: they are replaced within a frame or two.
pub const PREVIEW_JPEG_QUALITY: u8 = 75;
/// JPEG quality of full frames when PNG is not worth its size.
pub const FULL_JPEG_QUALITY: u8 = 92;
/// A full frame goes as PNG unless the PNG is more than this many times the JPEG.
pub const PNG_SIZE_RATIO: usize = 3;

/// Encodes opaque RGBA8 as PNG (RGB, fast compression).
pub fn png_rgb(rgba: &[u8], width: u32, height: u32) -> Result<Vec<u8>, ServerError> {
    let rgb = drop_alpha(rgba);
    let mut out = Vec::new();
    {
        let mut enc = png::Encoder::new(&mut out, width, height);
        enc.set_color(png::ColorType::Rgb);
        enc.set_depth(png::BitDepth::Eight);
        enc.set_compression(png::Compression::Fast);
        let mut w = enc
            .write_header()
            .map_err(|e| ServerError::Encode(e.to_string()))?;
        w.write_image_data(&rgb)
            .map_err(|e| ServerError::Encode(e.to_string()))?;
    }
    Ok(out)
}

/// Encodes opaque RGBA8 as baseline JPEG.
pub fn jpeg(rgba: &[u8], width: u32, height: u32, quality: u8) -> Result<Vec<u8>, ServerError> {
    let (w, h) = (
        u16::try_from(width).map_err(|_| ServerError::Encode("image too wide for JPEG".into()))?,
        u16::try_from(height).map_err(|_| ServerError::Encode("image too tall for JPEG".into()))?,
    );
    let rgb = drop_alpha(rgba);
    let mut out = Vec::new();
    jpeg_encoder::Encoder::new(&mut out, quality)
        .encode(&rgb, w, h, jpeg_encoder::ColorType::Rgb)
        .map_err(|e| ServerError::Encode(e.to_string()))?;
    Ok(out)
}

fn drop_alpha(rgba: &[u8]) -> Vec<u8> {
    rgba.chunks_exact(4)
        .flat_map(|p| [p[0], p[1], p[2]])
        .collect()
}

/// Encodes a frame of the given quality; returns the format name and the bytes.
pub fn encode(
    rgba: &[u8],
    width: u32,
    height: u32,
    quality: Quality,
    choice: FormatChoice,
) -> Result<(&'static str, Vec<u8>), ServerError> {
    match (quality, choice) {
        (Quality::Save, _) | (_, FormatChoice::Png) => Ok(("png", png_rgb(rgba, width, height)?)),
        (Quality::Preview, _) => Ok(("jpeg", jpeg(rgba, width, height, PREVIEW_JPEG_QUALITY)?)),
        (Quality::Full, FormatChoice::Jpeg) => {
            Ok(("jpeg", jpeg(rgba, width, height, FULL_JPEG_QUALITY)?))
        }
        (Quality::Full, FormatChoice::Auto) => {
            let png = png_rgb(rgba, width, height)?;
            let jpg = jpeg(rgba, width, height, FULL_JPEG_QUALITY)?;
            if png.len() > PNG_SIZE_RATIO * jpg.len() {
                Ok(("jpeg", jpg))
            } else {
                Ok(("png", png))
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn gradient(w: u32, h: u32) -> Vec<u8> {
        (0..w * h)
            .flat_map(|i| [(i % w * 255 / w) as u8, (i / w * 255 / h) as u8, 40, 255])
            .collect()
    }

    #[test]
    fn png_decodes_to_the_same_pixels() {
        let img = gradient(13, 7);
        let bytes = png_rgb(&img, 13, 7).unwrap();
        let dec = png::Decoder::new(std::io::Cursor::new(bytes));
        let mut r = dec.read_info().unwrap();
        let mut buf = vec![0; r.output_buffer_size()];
        let info = r.next_frame(&mut buf).unwrap();
        assert_eq!((info.width, info.height), (13, 7));
        assert_eq!(&buf[..info.buffer_size()], &drop_alpha(&img)[..]);
    }

    #[test]
    fn formats_follow_quality() {
        let img = gradient(32, 32);
        let f = |q, c| encode(&img, 32, 32, q, c).unwrap().0;
        assert_eq!(f(Quality::Preview, FormatChoice::Auto), "jpeg");
        assert_eq!(f(Quality::Save, FormatChoice::Jpeg), "png");
        assert_eq!(f(Quality::Full, FormatChoice::Jpeg), "jpeg");
        let (fmt, bytes) = encode(&img, 32, 32, Quality::Preview, FormatChoice::Auto).unwrap();
        assert_eq!(fmt, "jpeg");
        assert_eq!(&bytes[..2], &[0xFF, 0xD8]);
    }
}
