//! Trilinear reconstruction of the voxel grid, clamped to the edge voxels.

use crate::math::Vec3;
use crate::volume::VoxelAddress;

/// Where voxels lie in an array: a volume's [`VoxelAddress`] (either order), or bare
/// dimensions for a row-order array.
pub trait Grid: Copy {
    fn dims(&self) -> [usize; 3];
    /// Index of voxel `(i, j, k)`.
    fn at(&self, i: usize, j: usize, k: usize) -> usize;
}

impl Grid for [usize; 3] {
    #[inline(always)]
    fn dims(&self) -> [usize; 3] {
        *self
    }
    #[inline(always)]
    fn at(&self, i: usize, j: usize, k: usize) -> usize {
        i + self[0] * (j + self[1] * k)
    }
}

impl Grid for &VoxelAddress {
    #[inline(always)]
    fn dims(&self) -> [usize; 3] {
        VoxelAddress::dims(self)
    }
    #[inline(always)]
    fn at(&self, i: usize, j: usize, k: usize) -> usize {
        VoxelAddress::at(self, i, j, k)
    }
}

/// Voxel element types the reference engine reads.
pub trait Voxel: Copy + Send + Sync + 'static {
    fn to_f64(self) -> f64;
}
impl Voxel for u8 {
    #[inline]
    fn to_f64(self) -> f64 {
        self as f64
    }
}
impl Voxel for u16 {
    #[inline]
    fn to_f64(self) -> f64 {
        self as f64
    }
}
impl Voxel for i16 {
    #[inline]
    fn to_f64(self) -> f64 {
        self as f64
    }
}
impl Voxel for f32 {
    #[inline]
    fn to_f64(self) -> f64 {
        self as f64
    }
}

/// Lower cell corner and weight along one axis for index coordinate `x` in `[0, n-1]`.
#[inline]
fn axis_cell(x: f64, n: usize) -> (usize, usize, f64) {
    if n == 1 {
        return (0, 0, 0.0);
    }
    let x = x.clamp(0.0, (n - 1) as f64);
    // x is in [0, n − 1] (or NaN, which `as` makes 0): truncation is its floor, without
    // the libm call `floor` is on the baseline x86-64 target.
    let i = (x as usize).min(n - 2);
    (i, i + 1, x - i as f64)
}

/// Trilinear interpolation at index-space point `p`, in double precision.
#[inline]
pub fn trilinear<T: Voxel, G: Grid>(data: &[T], grid: G, p: Vec3) -> f64 {
    let dims = grid.dims();
    let (x0, x1, fx) = axis_cell(p.x, dims[0]);
    let (y0, y1, fy) = axis_cell(p.y, dims[1]);
    let (z0, z1, fz) = axis_cell(p.z, dims[2]);
    let at = |x: usize, y: usize, z: usize| data[grid.at(x, y, z)].to_f64();
    let lerp = |a: f64, b: f64, w: f64| a + (b - a) * w;
    let c00 = lerp(at(x0, y0, z0), at(x1, y0, z0), fx);
    let c10 = lerp(at(x0, y1, z0), at(x1, y1, z0), fx);
    let c01 = lerp(at(x0, y0, z1), at(x1, y0, z1), fx);
    let c11 = lerp(at(x0, y1, z1), at(x1, y1, z1), fx);
    lerp(lerp(c00, c10, fy), lerp(c01, c11, fy), fz)
}

/// Gradient of the reconstructed field at `p` by central differences one voxel apart,
/// in data units per model unit (spacing respected).
#[inline]
pub fn gradient<T: Voxel, G: Grid>(data: &[T], grid: G, p: Vec3, spacing: Vec3) -> Vec3 {
    let d = |o: Vec3| trilinear(data, grid, p + o) - trilinear(data, grid, p - o);
    Vec3::new(
        d(Vec3::new(1.0, 0.0, 0.0)) / (2.0 * spacing.x),
        d(Vec3::new(0.0, 1.0, 0.0)) / (2.0 * spacing.y),
        d(Vec3::new(0.0, 0.0, 1.0)) / (2.0 * spacing.z),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    fn grid(dims: [usize; 3], f: impl Fn(usize, usize, usize) -> f32) -> Vec<f32> {
        let mut v = Vec::new();
        for z in 0..dims[2] {
            for y in 0..dims[1] {
                for x in 0..dims[0] {
                    v.push(f(x, y, z));
                }
            }
        }
        v
    }

    #[test]
    fn equals_the_voxel_at_grid_points() {
        let dims = [5, 4, 3];
        let data = grid(dims, |x, y, z| ((x * 7 + y * 13 + z * 29) % 17) as f32);
        for z in 0..3 {
            for y in 0..4 {
                for x in 0..5 {
                    let p = Vec3::new(x as f64, y as f64, z as f64);
                    let want = data[x + 5 * (y + 4 * z)] as f64;
                    assert_eq!(trilinear(&data, dims, p), want);
                }
            }
        }
    }

    #[test]
    fn is_exact_on_a_linear_field() {
        let dims = [6, 5, 4];
        let f = |x: f64, y: f64, z: f64| 2.0 * x - 3.0 * y + 0.5 * z + 7.0;
        let data = grid(dims, |x, y, z| f(x as f64, y as f64, z as f64) as f32);
        for p in [(0.3, 1.7, 2.2), (4.99, 0.01, 0.5), (2.5, 2.5, 2.5)] {
            let got = trilinear(&data, dims, Vec3::new(p.0, p.1, p.2));
            assert!((got - f(p.0, p.1, p.2)).abs() < 1e-9, "{p:?}");
        }
        let g = gradient(
            &data,
            dims,
            Vec3::new(2.5, 2.0, 1.5),
            Vec3::new(1.0, 2.0, 0.5),
        );
        assert!((g.x - 2.0).abs() < 1e-9 && (g.y + 1.5).abs() < 1e-9 && (g.z - 1.0).abs() < 1e-9);
    }

    #[test]
    fn clamps_outside_and_handles_single_voxel_axes() {
        let data = vec![3.0f32, 5.0];
        assert_eq!(trilinear(&data, [2, 1, 1], Vec3::new(-0.5, 0.3, -2.0)), 3.0);
        assert_eq!(trilinear(&data, [2, 1, 1], Vec3::new(1.4, 0.0, 0.0)), 5.0);
        assert_eq!(trilinear(&data, [2, 1, 1], Vec3::new(0.5, 0.0, 0.0)), 4.0);
    }
}
