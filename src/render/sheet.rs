//! Pictures side by side with captions (the embedded 8×8 bitmap font of `font8x8`), and PNG
//! output.

use super::{BACKGROUND, Image};
use crate::Result;
use crate::mesh::io::write_atomically;
use font8x8::UnicodeFonts;
use std::path::Path;

/// A picture and its caption.
#[derive(Clone, Debug)]
pub struct Panel {
    pub image: Image,
    pub caption: String,
}

const TEXT: [u8; 3] = [40, 40, 48];

/// The pixel scale of the font for captions under panels `width` pixels wide: as large as the
/// longest caption line allows with a character's gap on either side, at most 3 (24-pixel
/// letters).
fn font_scale(width: u32, longest: usize) -> u32 {
    let fit = width / (8 * (longest as u32 + 2));
    fit.clamp(1, 3)
}

/// Put `panels` (all of one height) side by side, each with its caption (one or more lines)
/// centred below.
pub fn sheet(panels: &[Panel]) -> Image {
    let height = panels.iter().map(|p| p.image.height).max().unwrap_or(0);
    let width: u32 = panels.iter().map(|p| p.image.width).sum();
    let longest = panels
        .iter()
        .flat_map(|p| p.caption.lines())
        .map(|l| l.chars().count())
        .max()
        .unwrap_or(1);
    let lines = panels
        .iter()
        .map(|p| p.caption.lines().count())
        .max()
        .unwrap_or(1) as u32;
    let narrowest = panels.iter().map(|p| p.image.width).min().unwrap_or(0);
    let scale = font_scale(narrowest, longest);
    let pad = 4 * scale;
    let line_height = 10 * scale;
    let strip = line_height * lines + 2 * pad;
    let mut out = Image::filled(width, height + strip, BACKGROUND);
    let mut x0 = 0;
    for p in panels {
        blit(&mut out, &p.image, x0, 0);
        for (i, line) in p.caption.lines().enumerate() {
            let text_w = 8 * scale * line.chars().count() as u32;
            let tx = x0 + p.image.width.saturating_sub(text_w) / 2;
            let ty = height + pad + i as u32 * line_height;
            draw_text(&mut out, line, tx, ty, scale, TEXT);
        }
        x0 += p.image.width;
    }
    out
}

fn blit(dst: &mut Image, src: &Image, x0: u32, y0: u32) {
    for y in 0..src.height.min(dst.height.saturating_sub(y0)) {
        let w = src.width.min(dst.width.saturating_sub(x0)) as usize;
        let s = 4 * (y * src.width) as usize;
        let d = 4 * ((y0 + y) * dst.width + x0) as usize;
        dst.rgba[d..d + 4 * w].copy_from_slice(&src.rgba[s..s + 4 * w]);
    }
}

/// Draw `text` with its top-left corner at (x0, y0), each font pixel `scale` pixels wide.
/// Characters the font lacks are drawn as '?'.
pub fn draw_text(img: &mut Image, text: &str, x0: u32, y0: u32, scale: u32, rgb: [u8; 3]) {
    for (i, ch) in text.chars().enumerate() {
        let glyph = font8x8::BASIC_FONTS
            .get(ch)
            .or_else(|| font8x8::BASIC_FONTS.get('?'))
            .unwrap_or([0; 8]);
        let cx = x0 + 8 * scale * i as u32;
        for (row, bits) in glyph.iter().enumerate() {
            for col in 0..8u32 {
                if bits >> col & 1 == 0 {
                    continue;
                }
                for dy in 0..scale {
                    for dx in 0..scale {
                        let (x, y) = (cx + col * scale + dx, y0 + row as u32 * scale + dy);
                        if x < img.width && y < img.height {
                            let p = 4 * (y * img.width + x) as usize;
                            img.rgba[p..p + 3].copy_from_slice(&rgb);
                        }
                    }
                }
            }
        }
    }
}

/// Write `img` as an 8-bit RGB PNG, atomically (temporary name, then rename).
pub fn write_png(path: &Path, img: &Image) -> Result<()> {
    write_atomically(path, |w| {
        let mut enc = png::Encoder::new(w, img.width, img.height);
        enc.set_color(png::ColorType::Rgb);
        enc.set_depth(png::BitDepth::Eight);
        enc.set_compression(png::Compression::High);
        enc.set_source_srgb(png::SrgbRenderingIntent::Perceptual);
        let mut writer = enc.write_header().map_err(std::io::Error::other)?;
        let rgb: Vec<u8> = img
            .rgba
            .chunks_exact(4)
            .flat_map(|p| [p[0], p[1], p[2]])
            .collect();
        writer
            .write_image_data(&rgb)
            .map_err(std::io::Error::other)?;
        writer.finish().map_err(std::io::Error::other)
    })
}
