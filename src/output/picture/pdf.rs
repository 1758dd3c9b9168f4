//! A plotters backend that writes a one-page vector PDF, with no system library: lines, rects,
//! polygons and circles as PDF paths, text as text in the bundled DejaVu Sans (embedded whole,
//! as a CID-keyed TrueType font with a ToUnicode map, so that the text can be searched and
//! copied). It lays text out as the bitmap backend does (same font, same metrics), so a PDF is
//! the PNG's picture in vectors. One pixel is 0.75 pt (96 per inch).

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::io::Write;
use std::path::{Path, PathBuf};

use ab_glyph::{Font, FontRef, GlyphId};
use plotters_backend::text_anchor::{HPos, VPos};
use plotters_backend::{BackendColor, BackendCoord, BackendStyle, BackendTextStyle};
use plotters_backend::{DrawingBackend, DrawingErrorKind, FontTransform};

use super::FONT;

/// Points per pixel.
const PT: f64 = 0.75;

pub struct PdfBackend {
    path: PathBuf,
    size: (u32, u32),
    /// The page's content stream, in pixel coordinates (y down, set up by its first `cm`).
    ops: String,
    /// Every glyph drawn and the character it stands for (the ToUnicode map).
    glyphs: BTreeMap<u16, char>,
    /// Opacities in use, each an ExtGState `/G<k>`.
    alphas: Vec<f64>,
    font: FontRef<'static>,
}

impl PdfBackend {
    pub fn new(path: &Path, size: (u32, u32)) -> PdfBackend {
        let ops = format!("{PT} 0 0 {} 0 {} cm\n", -PT, size.1 as f64 * PT);
        PdfBackend {
            path: path.to_path_buf(),
            size,
            ops,
            glyphs: BTreeMap::new(),
            alphas: Vec::new(),
            font: FontRef::try_from_slice(FONT).expect("the bundled font loads"),
        }
    }

    /// Set fill (`rg`) or stroke (`RG`) colour and the opacity of what follows.
    fn color(&mut self, c: BackendColor, op: &str) {
        let (r, g, b) = c.rgb;
        let k = match self.alphas.iter().position(|&a| a == c.alpha) {
            Some(k) => k,
            None => {
                self.alphas.push(c.alpha);
                self.alphas.len() - 1
            }
        };
        let f = |v: u8| v as f64 / 255.0;
        let _ = writeln!(self.ops, "/G{k} gs {:.4} {:.4} {:.4} {op}", f(r), f(g), f(b));
    }

    fn stroke<S: BackendStyle>(&mut self, style: &S) {
        self.color(style.color(), "RG");
        let _ = writeln!(self.ops, "{} w 1 J 1 j", style.stroke_width().max(1));
    }

    /// A path through `points` (closed if asked).
    fn path(&mut self, points: &[BackendCoord], close: bool) {
        for (k, (x, y)) in points.iter().enumerate() {
            let _ = writeln!(self.ops, "{x} {y} {}", if k == 0 { "m" } else { "l" });
        }
        if close {
            self.ops.push_str("h\n");
        }
    }

    /// The whole file: catalog, page, content, font (Type0 over a CIDFontType2 with the
    /// TrueType file embedded) and ToUnicode map.
    fn document(&self) -> Vec<u8> {
        let (w, h) = (self.size.0 as f64 * PT, self.size.1 as f64 * PT);
        let upem = self.font.units_per_em().unwrap_or(2048.0) as f64;
        let scale = 1000.0 / upem;
        let mut widths = String::new();
        for &gid in self.glyphs.keys() {
            let adv = self.font.h_advance_unscaled(GlyphId(gid)) as f64 * scale;
            let _ = write!(widths, "{gid} [{}] ", adv.round());
        }
        let mut cmap = String::from(
            "/CIDInit /ProcSet findresource begin 12 dict begin begincmap\n\
             /CIDSystemInfo << /Registry (Adobe) /Ordering (UCS) /Supplement 0 >> def\n\
             /CMapName /Adobe-Identity-UCS def /CMapType 2 def\n\
             1 begincodespacerange <0000> <FFFF> endcodespacerange\n",
        );
        let pairs: Vec<(&u16, &char)> = self.glyphs.iter().collect();
        for chunk in pairs.chunks(100) {
            let _ = writeln!(cmap, "{} beginbfchar", chunk.len());
            for (gid, c) in chunk {
                let mut units = [0u16; 2];
                let hex: String =
                    c.encode_utf16(&mut units).iter().map(|u| format!("{u:04X}")).collect();
                let _ = writeln!(cmap, "<{gid:04X}> <{hex}>");
            }
            cmap.push_str("endbfchar\n");
        }
        cmap.push_str("endcmap CMapName currentdict /CMap defineresource pop end end\n");
        let states: String = self
            .alphas
            .iter()
            .enumerate()
            .map(|(k, a)| format!("/G{k} << /ca {a:.4} /CA {a:.4} >> "))
            .collect();
        let (asc, desc) = (self.font.ascent_unscaled() as f64, self.font.descent_unscaled() as f64);
        let objects: Vec<Vec<u8>> = vec![
            b"<< /Type /Catalog /Pages 2 0 R >>".to_vec(),
            b"<< /Type /Pages /Kids [3 0 R] /Count 1 >>".to_vec(),
            format!(
                "<< /Type /Page /Parent 2 0 R /MediaBox [0 0 {w} {h}] /Contents 4 0 R \
                 /Resources << /Font << /F1 5 0 R >> /ExtGState << {states}>> >> >>"
            )
            .into_bytes(),
            stream("", self.ops.as_bytes()),
            b"<< /Type /Font /Subtype /Type0 /BaseFont /DejaVuSans /Encoding /Identity-H \
               /DescendantFonts [6 0 R] /ToUnicode 9 0 R >>"
                .to_vec(),
            format!(
                "<< /Type /Font /Subtype /CIDFontType2 /BaseFont /DejaVuSans \
                 /CIDSystemInfo << /Registry (Adobe) /Ordering (Identity) /Supplement 0 >> \
                 /FontDescriptor 7 0 R /CIDToGIDMap /Identity /DW 1000 /W [{widths}] >>"
            )
            .into_bytes(),
            format!(
                "<< /Type /FontDescriptor /FontName /DejaVuSans /Flags 32 \
                 /FontBBox [-2090 -948 3673 2524] /ItalicAngle 0 /Ascent {} /Descent {} \
                 /CapHeight {} /StemV 80 /FontFile2 8 0 R >>",
                (asc * scale).round(),
                (desc * scale).round(),
                (0.729 * 1000.0_f64).round()
            )
            .into_bytes(),
            stream(&format!("/Length1 {}", FONT.len()), FONT),
            stream("", cmap.as_bytes()),
        ];
        let mut out = b"%PDF-1.7\n%\xe2\xe3\xcf\xd3\n".to_vec();
        let mut offsets = Vec::with_capacity(objects.len());
        for (k, body) in objects.iter().enumerate() {
            offsets.push(out.len());
            out.extend(format!("{} 0 obj\n", k + 1).as_bytes());
            out.extend(body);
            out.extend(b"\nendobj\n");
        }
        let xref = out.len();
        out.extend(format!("xref\n0 {}\n0000000000 65535 f \n", objects.len() + 1).as_bytes());
        for o in offsets {
            out.extend(format!("{o:010} 00000 n \n").as_bytes());
        }
        out.extend(
            format!(
                "trailer\n<< /Size {} /Root 1 0 R >>\nstartxref\n{xref}\n%%EOF\n",
                objects.len() + 1
            )
            .as_bytes(),
        );
        out
    }
}

/// A Flate-compressed stream object with the extra dictionary entries `dict`.
fn stream(dict: &str, data: &[u8]) -> Vec<u8> {
    let z = miniz_oxide::deflate::compress_to_vec_zlib(data, 6);
    let mut v =
        format!("<< /Length {} /Filter /FlateDecode {dict} >>\nstream\n", z.len()).into_bytes();
    v.extend(z);
    v.extend(b"\nendstream");
    v
}

type Result<T = ()> = std::result::Result<T, DrawingErrorKind<std::io::Error>>;

impl DrawingBackend for PdfBackend {
    type ErrorType = std::io::Error;

    fn get_size(&self) -> (u32, u32) {
        self.size
    }

    fn ensure_prepared(&mut self) -> Result {
        Ok(())
    }

    fn present(&mut self) -> Result {
        let mut f = std::fs::File::create(&self.path).map_err(DrawingErrorKind::DrawingError)?;
        f.write_all(&self.document()).map_err(DrawingErrorKind::DrawingError)
    }

    fn draw_pixel(&mut self, (x, y): BackendCoord, color: BackendColor) -> Result {
        if color.alpha > 0.0 {
            self.color(color, "rg");
            let _ = writeln!(self.ops, "{x} {y} 1 1 re f");
        }
        Ok(())
    }

    fn draw_line<S: BackendStyle>(
        &mut self,
        from: BackendCoord,
        to: BackendCoord,
        s: &S,
    ) -> Result {
        if s.color().alpha > 0.0 {
            self.stroke(s);
            self.path(&[from, to], false);
            self.ops.push_str("S\n");
        }
        Ok(())
    }

    fn draw_rect<S: BackendStyle>(
        &mut self,
        (x0, y0): BackendCoord,
        (x1, y1): BackendCoord,
        s: &S,
        fill: bool,
    ) -> Result {
        if s.color().alpha == 0.0 {
            return Ok(());
        }
        // Filled as the bitmap fills it, both corners included: neighbouring cells overlap
        // by a hairline instead of leaving a seam.
        match fill {
            true => {
                self.color(s.color(), "rg");
                let _ = writeln!(self.ops, "{x0} {y0} {} {} re f", x1 - x0 + 1, y1 - y0 + 1);
            }
            false => {
                self.stroke(s);
                let _ = writeln!(self.ops, "{x0} {y0} {} {} re S", x1 - x0, y1 - y0);
            }
        }
        Ok(())
    }

    fn draw_path<S: BackendStyle, I: IntoIterator<Item = BackendCoord>>(
        &mut self,
        path: I,
        s: &S,
    ) -> Result {
        let points: Vec<BackendCoord> = path.into_iter().collect();
        if s.color().alpha > 0.0 && points.len() > 1 {
            self.stroke(s);
            self.path(&points, false);
            self.ops.push_str("S\n");
        }
        Ok(())
    }

    fn fill_polygon<S: BackendStyle, I: IntoIterator<Item = BackendCoord>>(
        &mut self,
        vert: I,
        s: &S,
    ) -> Result {
        let points: Vec<BackendCoord> = vert.into_iter().collect();
        if s.color().alpha > 0.0 && points.len() > 2 {
            self.color(s.color(), "rg");
            self.path(&points, true);
            self.ops.push_str("f\n");
        }
        Ok(())
    }

    fn draw_circle<S: BackendStyle>(
        &mut self,
        (cx, cy): BackendCoord,
        radius: u32,
        s: &S,
        fill: bool,
    ) -> Result {
        if s.color().alpha == 0.0 {
            return Ok(());
        }
        match fill {
            true => self.color(s.color(), "rg"),
            false => self.stroke(s),
        }
        // Four cubic Béziers.
        let (x, y, r) = (cx as f64, cy as f64, radius as f64);
        let k = 0.5523 * r;
        let _ = writeln!(
            self.ops,
            "{} {y} m {} {} {} {} {x} {} c {} {} {} {} {} {y} c {} {} {} {} {x} {} c {} {} {} {} {} {y} c {}",
            x + r,
            x + r, y + k, x + k, y + r, y + r,
            x - k, y + r, x - r, y + k, x - r,
            x - r, y - k, x - k, y - r, y - r,
            x + k, y - r, x + r, y - k, x + r,
            if fill { "f" } else { "S" }
        );
        Ok(())
    }

    fn draw_text<T: BackendTextStyle>(
        &mut self,
        text: &str,
        style: &T,
        pos: BackendCoord,
    ) -> Result {
        let color = style.color();
        if color.alpha == 0.0 || text.is_empty() {
            return Ok(());
        }
        // The bitmap backend's layout: the box of `layout_box` put at the anchor, the
        // baseline half the size below its top, rotated about `pos`.
        let ((x0, y0), (x1, y1)) =
            style.layout_box(text).map_err(|e| DrawingErrorKind::FontError(Box::new(e)))?;
        let (width, height) = (x1 - x0, y1 - y0);
        let dx = match style.anchor().h_pos {
            HPos::Left => 0,
            HPos::Right => -width,
            HPos::Center => -width / 2,
        };
        let dy = match style.anchor().v_pos {
            VPos::Top => 0,
            VPos::Center => -height / 2,
            VPos::Bottom => -height,
        };
        let size = style.size();
        let (bx, by) = (dx as f64, dy as f64 + size / 2.0);
        // Unit vectors of the text's direction and of its glyphs' up, in pixels (y down).
        let (ux, uy) = match style.transform() {
            FontTransform::Rotate90 => (0.0, 1.0),
            FontTransform::Rotate180 => (-1.0, 0.0),
            FontTransform::Rotate270 => (0.0, -1.0),
            _ => (1.0, 0.0),
        };
        let (ox, oy) = (pos.0 as f64 + bx * ux - by * uy, pos.1 as f64 + bx * uy + by * ux);
        let em = size * self.font.units_per_em().unwrap_or(2048.0) as f64
            / (self.font.ascent_unscaled() - self.font.descent_unscaled()) as f64;
        let mut hex = String::with_capacity(4 * text.len());
        for c in text.chars() {
            let gid = self.font.glyph_id(c).0;
            self.glyphs.entry(gid).or_insert(c);
            let _ = write!(hex, "{gid:04X}");
        }
        self.color(color, "rg");
        let _ = writeln!(
            self.ops,
            "BT /F1 1 Tf {:.3} {:.3} {:.3} {:.3} {ox:.2} {oy:.2} Tm <{hex}> Tj ET",
            ux * em,
            uy * em,
            uy * em,
            -ux * em
        );
        Ok(())
    }
}
