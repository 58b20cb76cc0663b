//! What the SIMD paths share about how their loops are built: one build of `run` per voxel
//! type and compositing mode (each loop keeps only its own constants in registers), and
//! the two entry points that pick the build. Each path (`avx2`, `avx512`) has its own
//! `geo`, `run` and `project`; the macros here expand inside it.

use super::Shared;
use crate::scene::Mode;

/// Voxel types, the first parameter of `run` and `project`.
pub const U8: u8 = 0;
pub const U16: u8 = 1;
pub const I16: u8 = 2;
pub const F32: u8 = 3;

/// What `run` composites, its second parameter: one loop for all three made unshaded
/// frames 2–12 % slower on AVX-512, 1–5 % on AVX2 (session 11).
pub const FLAT: u8 = 0;
pub const SHADED: u8 = 1;
pub const MIP: u8 = 2;

/// The compositing `run` is built for in this frame.
pub fn compositing(sh: &Shared) -> u8 {
    match (sh.mode == Mode::Dvr, sh.light.is_some()) {
        (true, false) => FLAT,
        (true, true) => SHADED,
        _ => MIP,
    }
}

/// One turn of `run`'s loop: with `$pipelined`, the batch fetched in the previous turn
/// comes out and `$next` waits for the next turn (the first turn only fetches, and the
/// loop ends when neither is left); without, `$next` comes out at once.
macro_rules! take_turn {
    ($held:ident, $next:ident, $pipelined:expr) => {
        if $pipelined {
            let cur = $held.take();
            $held = $next;
            match cur {
                Some(x) => x,
                None if $held.is_some() => continue,
                None => break,
            }
        } else {
            match $next {
                Some(x) => x,
                None => break,
            }
        }
    };
}

/// `run` for a voxel type and a compositing (both known only at run time).
macro_rules! run_for {
    ($kind:expr, $mode:expr, $($arg:expr),*) => {
        match ($kind, $mode) {
            (U8, FLAT) => run::<U8, FLAT>($($arg),*),
            (U8, SHADED) => run::<U8, SHADED>($($arg),*),
            (U8, _) => run::<U8, MIP>($($arg),*),
            (U16, FLAT) => run::<U16, FLAT>($($arg),*),
            (U16, SHADED) => run::<U16, SHADED>($($arg),*),
            (U16, _) => run::<U16, MIP>($($arg),*),
            (I16, FLAT) => run::<I16, FLAT>($($arg),*),
            (I16, SHADED) => run::<I16, SHADED>($($arg),*),
            (I16, _) => run::<I16, MIP>($($arg),*),
            (_, FLAT) => run::<F32, FLAT>($($arg),*),
            (_, SHADED) => run::<F32, SHADED>($($arg),*),
            (_, _) => run::<F32, MIP>($($arg),*),
        }
    };
}

/// A path's `render` (one ray) and `render_rays` (a run of DVR or MIP rays sharing one
/// set-up of the vector constants), built for the target features `$features`.
macro_rules! entry_points {
    ($features:literal) => {
        /// Renders one ray.
        ///
        /// # Safety
        /// The CPU must support the features this path is built for.
        #[target_feature(enable = $features)]
        pub(crate) unsafe fn render(
            sh: &Shared,
            v: &View,
            ray: &RaySetup,
            ranges: &[Range<u32>],
            filter: Option<&Filter>,
        ) -> Raw {
            let (geo, kind) = geo(sh, v);
            if matches!(
                sh.mode,
                Mode::MinIp | Mode::Average | Mode::Isosurface { .. }
            ) {
                return match kind {
                    U8 => project::<U8>(sh, v, &geo, ray, ranges),
                    U16 => project::<U16>(sh, v, &geo, ray, ranges),
                    I16 => project::<I16>(sh, v, &geo, ray, ranges),
                    _ => project::<F32>(sh, v, &geo, ray, ranges),
                };
            }
            run_for!(kind, compositing(sh), sh, v, &geo, ray, ranges, filter)
        }

        /// DVR or MIP rays in turn (`None`: no work, no result), sharing one set-up of
        /// the vector constants: [`render`] for a run of rays without refining filters.
        ///
        /// # Safety
        /// As [`render`].
        #[target_feature(enable = $features)]
        pub(crate) unsafe fn render_rays<'r>(
            sh: &Shared,
            v: &View,
            rays: impl Iterator<Item = Option<(RaySetup<'r>, &'r [Range<u32>])>>,
            mut out: impl FnMut(Option<Raw>),
        ) {
            debug_assert!(matches!(sh.mode, Mode::Dvr | Mode::Mip));
            let (geo, kind) = geo(sh, v);
            let mode = compositing(sh);
            for r in rays {
                out(r.map(|(ray, ranges)| run_for!(kind, mode, sh, v, &geo, &ray, ranges, None)));
            }
        }
    };
}
