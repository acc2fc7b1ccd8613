//! Transfer functions with VTK semantics, and the lookup tables the integrators read.
//!
//! - [`PiecewiseFunction`] is `vtkPiecewiseFunction`: nodes `(x, y, midpoint, sharpness)`, clamped
//!   outside the node range, each segment shaped by its *left* node's midpoint and sharpness.
//! - [`ColorFunction`] is `vtkColorTransferFunction` in RGB space: the same scheme per channel.
//! - [`LabelTable`] maps integer labels to RGBA, with a defined fallback for ids it does not list.
//! - [`ScalarLut`] tabulates colour and opacity over the volume's value range once per render, with
//!   the opacity correction for the step already applied, as VTK's mappers do.

pub mod avx2;
pub mod lut;

pub use lut::{correct_opacity, LutEntry, ScalarLut, VisibilityKey, CONTINUOUS_LUT_SIZE, MAX_DENSE_LABELS};

use crate::error::{Error, Result};

/// One transfer-function node: the value at `x`, and the shape of the segment to the next node.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Node<const N: usize> {
    pub x: f64,
    pub y: [f64; N],
    /// Where in the segment the value is half-way between this node and the next (0..1, VTK 0.5).
    pub midpoint: f64,
    /// 0 = linear (VTK's default), 1 = a step at the midpoint.
    pub sharpness: f64,
}

impl<const N: usize> Node<N> {
    pub fn linear(x: f64, y: [f64; N]) -> Self {
        Node { x, y, midpoint: 0.5, sharpness: 0.0 }
    }
}

/// A VTK-style piecewise function with `N` channels (1 for opacity, 3 for colour).
#[derive(Clone, Debug, PartialEq)]
pub struct Piecewise<const N: usize> {
    nodes: Vec<Node<N>>,
}

pub type PiecewiseFunction = Piecewise<1>;

pub type ColorFunction = Piecewise<3>;

impl<const N: usize> Piecewise<N> {
    /// Validates and builds the function. `field` names it in errors (e.g. `"opacity"`), and
    /// `y_range` is the allowed range of each channel (`[0, 1]` for opacity and colour).
    pub fn new(field: &str, nodes: Vec<Node<N>>, y_range: (f64, f64)) -> Result<Self> {
        if nodes.is_empty() {
            return Err(Error::tf(field, "needs at least one point"));
        }
        for (n, node) in nodes.iter().enumerate() {
            if !node.x.is_finite() {
                return Err(Error::tf(field, format!("point {n} has x = {}; x must be finite", node.x)));
            }
            for (c, &y) in node.y.iter().enumerate() {
                if !(y.is_finite() && y >= y_range.0 && y <= y_range.1) {
                    return Err(Error::tf(
                        field,
                        format!(
                            "point {n} (x = {}) has value[{c}] = {y}; values must lie in [{}, {}]",
                            node.x, y_range.0, y_range.1
                        ),
                    ));
                }
            }
            if !(node.midpoint.is_finite() && (0.0..=1.0).contains(&node.midpoint)) {
                return Err(Error::tf(field, format!("point {n} has midpoint {}; it must lie in [0, 1]", node.midpoint)));
            }
            if !(node.sharpness.is_finite() && (0.0..=1.0).contains(&node.sharpness)) {
                return Err(Error::tf(field, format!("point {n} has sharpness {}; it must lie in [0, 1]", node.sharpness)));
            }
            if n > 0 {
                let prev = nodes[n - 1].x;
                if node.x == prev {
                    return Err(Error::tf(
                        field,
                        format!("points {} and {n} share x = {prev}; x values must be distinct", n - 1),
                    ));
                }
                if node.x < prev {
                    return Err(Error::tf(
                        field,
                        format!(
                            "point {n} has x = {} after point {} with x = {prev}; points must be in increasing x",
                            node.x,
                            n - 1
                        ),
                    ));
                }
            }
        }
        // Finite ends can still be a span no f64 holds (-1e308 to 1e308): every table position
        // is then NaN, which would index nothing.
        let (first, last) = (nodes[0].x, nodes[nodes.len() - 1].x);
        if !(last - first).is_finite() {
            return Err(Error::tf(
                field,
                format!("points span x = {first:e} to {last:e}, wider than the largest float; narrow it"),
            ));
        }
        Ok(Piecewise { nodes })
    }

    pub fn nodes(&self) -> &[Node<N>] {
        &self.nodes
    }

    /// `(first x, last x)`.
    pub fn x_range(&self) -> (f64, f64) {
        (self.nodes[0].x, self.nodes[self.nodes.len() - 1].x)
    }

    /// The function at `x` (VTK `GetValue`/`GetColor` with clamping on).
    pub fn eval(&self, x: f64) -> [f64; N] {
        let nodes = &self.nodes;
        let last = nodes.len() - 1;
        if x <= nodes[0].x {
            return nodes[0].y;
        }
        if x >= nodes[last].x {
            return nodes[last].y;
        }
        // First node with X > x (strict), as VTK searches.
        let hi = nodes.partition_point(|n| n.x <= x);
        let (n1, n2) = (&nodes[hi - 1], &nodes[hi]);
        let mut out = [0.0; N];
        let s = (x - n1.x) / (n2.x - n1.x);
        for c in 0..N {
            out[c] = shape_segment(s, n1.y[c], n2.y[c], n1.midpoint, n1.sharpness);
        }
        out
    }
}

/// The value at fraction `s` of a segment from `y1` to `y2` shaped by the left node's midpoint and
/// sharpness (vtkPiecewiseFunction::GetTable, one segment).
pub fn shape_segment(s: f64, y1: f64, y2: f64, midpoint: f64, sharpness: f64) -> f64 {
    let m = midpoint.clamp(1e-5, 1.0 - 1e-5);
    let s = if s < m { 0.5 * s / m } else { 0.5 + 0.5 * (s - m) / (1.0 - m) };
    if sharpness > 0.99 {
        return if s < 0.5 { y1 } else { y2 };
    }
    if sharpness < 0.01 {
        return (1.0 - s) * y1 + s * y2;
    }
    // The compressed Hermite curve VTK uses between linear and step.
    let s = if s < 0.5 {
        0.5 * (s * 2.0).powf(1.0 + 10.0 * sharpness)
    } else if s > 0.5 {
        1.0 - 0.5 * ((1.0 - s) * 2.0).powf(1.0 + 10.0 * sharpness)
    } else {
        s
    };
    let ss = s * s;
    let sss = ss * s;
    let h1 = 2.0 * sss - 3.0 * ss + 1.0;
    let h2 = -2.0 * sss + 3.0 * ss;
    let h3 = sss - 2.0 * ss + s;
    let h4 = sss - ss;
    let slope = (y2 - y1) * (1.0 - sharpness);
    let v = h1 * y1 + h2 * y2 + h3 * slope + h4 * slope;
    v.clamp(y1.min(y2), y1.max(y2))
}

/// RGBA for integer labels. Ids not in the table get `fallback` (see [`LabelTable::fallback_color`]).
#[derive(Clone, Debug, PartialEq)]
pub struct LabelTable {
    /// Sorted by label id, ids unique.
    entries: Vec<(i64, [f32; 4])>,
    /// What an id missing from the table gets.
    pub missing: MissingLabel,
    /// Per-label gradient-opacity functions (smooth label mode), by id; labels not listed use
    /// the property's. `x` is the magnitude of the label's indicator gradient per mean voxel
    /// spacing: 0 inside a region, about 1 across its boundary.
    pub gradient_opacity: Vec<(i64, PiecewiseFunction)>,
}

/// The defined result for a label id that the table does not list.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum MissingLabel {
    /// Fully transparent.
    Hidden,
    /// A deterministic colour from the id (see [`LabelTable::fallback_color`]) with this opacity.
    HashedColor { opacity: f32 },
}

impl LabelTable {
    pub fn new(mut entries: Vec<(i64, [f32; 4])>, missing: MissingLabel) -> Result<Self> {
        for (id, rgba) in &entries {
            if rgba.iter().any(|v| !(v.is_finite() && (0.0..=1.0).contains(v))) {
                return Err(Error::tf("labels", format!("label {id} has RGBA {rgba:?}; components must lie in [0, 1]")));
            }
        }
        entries.sort_by_key(|e| e.0);
        for pair in entries.windows(2) {
            if pair[0].0 == pair[1].0 {
                return Err(Error::tf("labels", format!("label {} is listed twice", pair[0].0)));
            }
        }
        if let MissingLabel::HashedColor { opacity } = missing {
            if !(opacity.is_finite() && (0.0..=1.0).contains(&opacity)) {
                return Err(Error::tf("labels", format!("fallback opacity {opacity} must lie in [0, 1]")));
            }
        }
        Ok(LabelTable { entries, missing, gradient_opacity: Vec::new() })
    }

    pub fn entries(&self) -> &[(i64, [f32; 4])] {
        &self.entries
    }

    /// RGBA of label `id`.
    pub fn get(&self, id: i64) -> [f32; 4] {
        match self.entries.binary_search_by_key(&id, |e| e.0) {
            Ok(n) => self.entries[n].1,
            Err(_) => match self.missing {
                MissingLabel::Hidden => [0.0; 4],
                MissingLabel::HashedColor { opacity } => {
                    let [r, g, b] = Self::fallback_color(id);
                    [r, g, b, opacity]
                }
            },
        }
    }

    /// A deterministic, well-spread colour for an id the table lacks: the hue walks the golden
    /// angle (so consecutive ids differ strongly), saturation 0.65, value 0.95.
    pub fn fallback_color(id: i64) -> [f32; 3] {
        const GOLDEN: f64 = 0.618_033_988_749_895;
        let h = (id as f64 * GOLDEN).rem_euclid(1.0) * 6.0;
        let (s, v) = (0.65, 0.95);
        let c = v * s;
        let x = c * (1.0 - ((h % 2.0) - 1.0).abs());
        let (r, g, b) = match h as u32 {
            0 => (c, x, 0.0),
            1 => (x, c, 0.0),
            2 => (0.0, c, x),
            3 => (0.0, x, c),
            4 => (x, 0.0, c),
            _ => (c, 0.0, x),
        };
        let m = v - c;
        [(r + m) as f32, (g + m) as f32, (b + m) as f32]
    }
}

/// How voxel values become colour and opacity.
#[derive(Clone, Debug, PartialEq)]
pub enum Classifier {
    /// Continuous data: a colour function and a scalar-opacity function.
    Continuous { color: ColorFunction, opacity: PiecewiseFunction },
    /// Integer label ids (a float volume's values are rounded to the nearest integer).
    Labels(LabelTable),
}

#[cfg(test)]
mod tests {
    use super::*;
    pub(crate) fn ramp() -> PiecewiseFunction {
        Piecewise::new("opacity", vec![Node::linear(0.0, [0.0]), Node::linear(10.0, [1.0])], (0.0, 1.0)).expect("valid")
    }

    #[test]
    fn piecewise_is_linear_and_clamped() {
        let f = ramp();
        assert_eq!(f.eval(-5.0), [0.0]);
        assert_eq!(f.eval(2.5), [0.25]);
        assert_eq!(f.eval(11.0), [1.0]);
    }

    #[test]
    fn midpoint_and_sharpness_follow_vtk() {
        let f = Piecewise::new(
            "opacity",
            vec![Node { x: 0.0, y: [0.0], midpoint: 0.25, sharpness: 0.0 }, Node::linear(1.0, [1.0])],
            (0.0, 1.0),
        )
        .expect("valid");
        // At the midpoint the value is half-way.
        assert!((f.eval(0.25)[0] - 0.5).abs() < 1e-12);
        let step = Piecewise::new(
            "opacity",
            vec![Node { x: 0.0, y: [0.0], midpoint: 0.5, sharpness: 1.0 }, Node::linear(1.0, [1.0])],
            (0.0, 1.0),
        )
        .expect("valid");
        assert_eq!(step.eval(0.49), [0.0]);
        assert_eq!(step.eval(0.51), [1.0]);
    }

    #[test]
    fn bad_points_name_the_problem() {
        let dup = Piecewise::new("opacity", vec![Node::linear(1.0, [0.0]), Node::linear(1.0, [1.0])], (0.0, 1.0));
        assert!(dup.unwrap_err().to_string().contains("share x = 1"));
        let order = Piecewise::new("color", vec![Node::linear(2.0, [0.0; 3]), Node::linear(1.0, [1.0; 3])], (0.0, 1.0));
        assert!(order.unwrap_err().to_string().contains("increasing"));
        let nan = Piecewise::new("opacity", vec![Node::linear(f64::NAN, [0.0])], (0.0, 1.0));
        assert!(nan.unwrap_err().to_string().contains("finite"));
        let big = Piecewise::new("opacity", vec![Node::linear(0.0, [1.5])], (0.0, 1.0));
        assert!(big.unwrap_err().to_string().contains("[0, 1]"));
        // Finite ends whose span overflows (a panic in the table build before).
        let wide = Piecewise::new("opacity", vec![Node::linear(-1e308, [0.0]), Node::linear(1e308, [1.0])], (0.0, 1.0));
        assert!(wide.unwrap_err().to_string().contains("wider than the largest float"));
        assert!(Piecewise::new("opacity", vec![Node::linear(-1e307, [0.0]), Node::linear(1e307, [1.0])], (0.0, 1.0)).is_ok());
    }
}
