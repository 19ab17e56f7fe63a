//! A raster's cells as a field's `interpolation = "raster"` reads them ([`Gridded`]): the
//! cell centres' coordinates along each axis, strictly increasing, and the values on that
//! rectilinear grid, no data as NaN. Built from a [`Raster`] of any georeferencing (a
//! north-up raster's rows are put south to north) or from a NetCDF variable's coordinate
//! variables (which may be unevenly spaced or decreasing).
//!
//! The scattered-sample interpolations (kNN, GP) read a raster as [`Samples`]; this type
//! keeps what those drop: which cell is next to which, and where the no-data cells are.

use super::{Raster, Samples};

/// Values on a rectilinear grid of cell centres.
#[derive(Debug, Clone, PartialEq)]
pub struct Gridded {
    /// Coordinates of the cell centres along x, y and z (depth), each strictly increasing;
    /// z is `[0.0]` for 2-D data.
    pub axes: [Vec<f64>; 3],
    /// Values in (z, y, x) order, x fastest; NaN = no data.
    pub values: Vec<f64>,
    /// Whether the data has a depth axis (a (z, y, x) NetCDF variable).
    pub three_d: bool,
}

/// The names of the axes in messages.
const AXES: [&str; 3] = ["x", "y", "z (depth)"];

impl Gridded {
    /// From each axis's coordinates in the data's own order (each strictly increasing or
    /// strictly decreasing) and the values in (z, y, x) order over them. A decreasing axis
    /// is reversed, with the values, so that every axis increases. An axis that is neither
    /// is an error naming it (bilinear interpolation needs to know a cell's neighbours).
    pub fn new(axes: [Vec<f64>; 3], values: Vec<f64>, three_d: bool) -> Result<Self, String> {
        let dims = [axes[0].len(), axes[1].len(), axes[2].len()];
        if dims.contains(&0) || dims.iter().product::<usize>() != values.len() {
            return Err(format!(
                "{} values on axes of {dims:?} coordinates",
                values.len()
            ));
        }
        let mut flip = [false; 3];
        for (d, a) in axes.iter().enumerate() {
            let up = a.windows(2).all(|w| w[1] > w[0]);
            let down = a.windows(2).all(|w| w[1] < w[0]);
            if !(up || down) || a.iter().any(|v| !v.is_finite()) {
                return Err(format!(
                    "the {} coordinates are not finite and strictly monotonic, which raster interpolation needs (use interpolation = \"knn\")",
                    AXES[d]
                ));
            }
            flip[d] = down && a.len() > 1;
        }
        let [nx, ny, nz] = dims;
        let at = |d: usize, n: usize, i: usize| if flip[d] { n - 1 - i } else { i };
        let values = if flip.contains(&true) {
            let mut out = Vec::with_capacity(values.len());
            for k in 0..nz {
                for i in 0..ny {
                    for j in 0..nx {
                        out.push(values[(at(2, nz, k) * ny + at(1, ny, i)) * nx + at(0, nx, j)]);
                    }
                }
            }
            out
        } else {
            values
        };
        let axes = {
            let mut axes = axes;
            for (d, a) in axes.iter_mut().enumerate() {
                if flip[d] {
                    a.reverse();
                }
            }
            axes
        };
        Ok(Self {
            axes,
            values,
            three_d,
        })
    }

    /// A raster's cells at their [`super::Georef`] positions (the same coordinates, bit for
    /// bit, as the raster's samples), cells equal to `nodata` (besides NaN) being no data.
    pub fn from_raster(r: &Raster, nodata: Option<f64>) -> Result<Self, String> {
        let g = r.georef;
        let x = (0..r.cols).map(|j| g.x0 + j as f64 * g.dx).collect();
        let y = (0..r.rows).map(|i| g.y0 + i as f64 * g.dy).collect();
        let values = r
            .values
            .iter()
            .map(|&v| if Some(v) == nodata { f64::NAN } else { v })
            .collect();
        Self::new([x, y, vec![0.0]], values, false)
    }

    /// Cells along x, y and z.
    pub fn dims(&self) -> [usize; 3] {
        [self.axes[0].len(), self.axes[1].len(), self.axes[2].len()]
    }

    /// The position of the cell at index `c` of [`Gridded::values`].
    pub fn point(&self, c: usize) -> [f64; 3] {
        let [nx, ny, _] = self.dims();
        [
            self.axes[0][c % nx],
            self.axes[1][c / nx % ny],
            self.axes[2][c / (nx * ny)],
        ]
    }

    /// The cells with data as samples, in the order of [`Gridded::values`].
    pub fn samples(&self) -> Samples {
        let (points, values) = (0..self.values.len())
            .filter(|&c| !self.values[c].is_nan())
            .map(|c| (self.point(c), self.values[c]))
            .unzip();
        Samples {
            points,
            values,
            three_d: self.three_d,
        }
    }
}
