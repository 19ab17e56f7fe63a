//! PNG copies of our SVG figures, rendered in-process with resvg (pure Rust): `plot --png`
//! needs no external tool. Text uses the one font shipped in `assets/fonts/` (DejaVu Sans,
//! Bitstream Vera licence) and never the machine's fonts, so a figure's PNG is the same
//! on every machine, whatever it has installed.

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use resvg::{tiny_skia, usvg};

use crate::episode_files::{write_atomic, WriteError};

/// The shipped font: plotters writes `font-family="sans-serif"`, which resolves to it.
const FONT: &[u8] = include_bytes!("../../assets/fonts/DejaVuSans.ttf");
const FONT_FAMILY: &str = "DejaVu Sans";

/// Why a PNG could not be made; each names the file.
#[derive(Debug, thiserror::Error)]
pub enum PngError {
    #[error("{path}: cannot read: {source}")]
    Read {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{path}: not an SVG resvg can render: {message}")]
    Parse { path: PathBuf, message: String },
    #[error("{path}: {message}")]
    Render { path: PathBuf, message: String },
    #[error(transparent)]
    Write(#[from] WriteError),
}

/// The fonts, resolved once per process: parsing a 750 kB font per figure would be
/// wasted work, and the resolver loads it only when a figure first has text.
fn fonts() -> &'static usvg::FontdbResolver {
    static FONTS: OnceLock<usvg::FontdbResolver> = OnceLock::new();
    FONTS.get_or_init(|| {
        usvg::FontdbResolver::new(|| {
            let mut db = usvg::fontdb::Database::new();
            db.load_font_data(FONT.to_vec());
            // Every generic family maps to the shipped font: a figure never asks the
            // system.
            db.set_sans_serif_family(FONT_FAMILY);
            db.set_serif_family(FONT_FAMILY);
            db.set_monospace_family(FONT_FAMILY);
            db.set_cursive_family(FONT_FAMILY);
            db.set_fantasy_family(FONT_FAMILY);
            db
        })
    })
}

/// Renders SVG text at its own size (one pixel per SVG unit) on a white background (as
/// a browser shows our figures) and encodes it as PNG. `name` labels errors.
pub fn render(svg: &[u8], name: &Path) -> Result<Vec<u8>, PngError> {
    let opts = usvg::Options {
        font_family: FONT_FAMILY.to_string(),
        ..usvg::Options::default()
    };
    let resolvers = usvg::Resolvers {
        font: fonts(),
        ..usvg::Resolvers::default()
    };
    let tree = usvg::Tree::from_data(svg, &opts, &resolvers).map_err(|e| PngError::Parse {
        path: name.to_path_buf(),
        message: e.to_string(),
    })?;
    let size = tree.size().to_int_size();
    let mut pixmap =
        tiny_skia::Pixmap::new(size.width(), size.height()).ok_or_else(|| PngError::Render {
            path: name.to_path_buf(),
            message: format!("cannot allocate a {}×{} image", size.width(), size.height()),
        })?;
    pixmap.fill(tiny_skia::Color::WHITE);
    resvg::render(&tree, tiny_skia::Transform::default(), &mut pixmap.as_mut());
    pixmap.encode_png().map_err(|e| PngError::Render {
        path: name.to_path_buf(),
        message: format!("cannot encode PNG: {e}"),
    })
}

/// Writes `figure.png` beside `figure.svg` (atomically, like every result file) and
/// returns its path.
pub fn svg_file_to_png(svg: &Path) -> Result<PathBuf, PngError> {
    let bytes = std::fs::read(svg).map_err(|source| PngError::Read {
        path: svg.to_path_buf(),
        source,
    })?;
    let png = render(&bytes, svg)?;
    let out = svg.with_extension("png");
    write_atomic(&out, &png)?;
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Decodes our PNG back to RGBA with tiny-skia's own decoder.
    fn decode(png: &[u8]) -> tiny_skia::Pixmap {
        tiny_skia::Pixmap::decode_png(png).expect("a PNG we wrote decodes")
    }

    fn dark_pixels(p: &tiny_skia::Pixmap) -> usize {
        p.pixels().iter().filter(|c| c.red() < 128).count()
    }

    #[test]
    fn text_renders_with_the_shipped_font() {
        // Black text on nothing else: with no font found, resvg drops text silently and
        // the image would be all white.
        let svg = br#"<svg xmlns="http://www.w3.org/2000/svg" width="200" height="40">
            <text x="5" y="30" font-family="sans-serif" font-size="24" fill="black">gpomcp 42</text></svg>"#;
        let img = decode(&render(svg, Path::new("t.svg")).unwrap());
        assert_eq!((img.width(), img.height()), (200, 40));
        assert!(
            dark_pixels(&img) > 100,
            "text drew {} dark pixels",
            dark_pixels(&img)
        );
        // A family the machine may or may not have resolves to the shipped font too: the
        // same pixels as sans-serif.
        let other = br#"<svg xmlns="http://www.w3.org/2000/svg" width="200" height="40">
            <text x="5" y="30" font-family="serif" font-size="24" fill="black">gpomcp 42</text></svg>"#;
        let img2 = decode(&render(other, Path::new("t.svg")).unwrap());
        assert_eq!(img.data(), img2.data());
    }

    #[test]
    fn shapes_land_where_the_svg_puts_them() {
        // A 10×10 black square at (20, 5) on a white 50×20 canvas: exactly 100 dark pixels,
        // all inside it (an independent count from the SVG's own geometry).
        let svg = br#"<svg xmlns="http://www.w3.org/2000/svg" width="50" height="20">
            <rect x="20" y="5" width="10" height="10" fill="black"/></svg>"#;
        let img = decode(&render(svg, Path::new("r.svg")).unwrap());
        assert_eq!(dark_pixels(&img), 100);
        let px = |x: u32, y: u32| img.pixel(x, y).unwrap();
        assert!(px(20, 5).red() < 128 && px(29, 14).red() < 128);
        assert_eq!(px(19, 5).red(), 255);
        assert_eq!(px(30, 14).red(), 255);
    }

    #[test]
    fn a_broken_svg_is_an_error_naming_the_file() {
        let e = render(b"<svg", Path::new("figs/broken.svg")).unwrap_err();
        assert!(
            e.to_string().starts_with("figs/broken.svg: not an SVG"),
            "{e}"
        );
    }
}
