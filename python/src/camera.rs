//! `volcast.Camera`: a view, resolved against the volume and the image size at render
//! time (an orbit fits the volume it looks at, as `volcast render` does).

use pyo3::prelude::*;
use volcast::camera::{Orbit, Projection};
use volcast::math::Vec3;
use volcast::{Camera, Volume, VoxelData};

use crate::errors;

#[derive(Clone, Debug)]
pub enum View {
    Orbit(Orbit),
    LookAt {
        eye: [f64; 3],
        target: [f64; 3],
        up: [f64; 3],
        projection: Projection,
    },
}

/// A view of a volume: `Camera.orbit(...)` (relative to the volume, like the CLI's flags)
/// or `Camera.look_at(...)` (absolute, in world units).
#[pyclass(name = "Camera", module = "volcast", frozen)]
#[derive(Clone)]
pub struct PyCamera {
    pub view: View,
}

impl PyCamera {
    /// The core camera for `volume` at `width`×`height`.
    pub fn resolve(&self, volume: &Volume, width: u32, height: u32) -> PyResult<Camera> {
        match &self.view {
            View::Orbit(o) => Camera::orbit(volume, o, width, height),
            View::LookAt {
                eye,
                target,
                up,
                projection,
            } => Camera::look_at(
                Vec3::from(*eye),
                Vec3::from(*target),
                Vec3::from(*up),
                *projection,
                width,
                height,
            ),
        }
        .map_err(errors::core)
    }

    pub fn default_orbit() -> PyCamera {
        PyCamera {
            view: View::Orbit(Orbit::default()),
        }
    }
}

/// A one-voxel volume to check a camera's numbers before any real volume is at hand.
fn probe_volume() -> Volume {
    Volume::new([1, 1, 1], VoxelData::U8(vec![0].into())).expect("1 voxel")
}

#[pymethods]
impl PyCamera {
    /// Orbit the volume's centre, as `volcast render --azimuth --elevation --zoom --ortho
    /// --fov` does. Angles in degrees; zoom 1 fits the volume's bounding sphere; `pan`
    /// shifts the view centre in units of the view height.
    #[staticmethod]
    #[pyo3(signature = (azimuth = 0.0, elevation = 0.0, zoom = 1.0, ortho = false, fov = 30.0, pan = (0.0, 0.0)))]
    fn orbit(
        azimuth: f64,
        elevation: f64,
        zoom: f64,
        ortho: bool,
        fov: f64,
        pan: (f64, f64),
    ) -> PyResult<PyCamera> {
        if !(fov.is_finite() && fov > 0.0 && fov < 179.0) {
            return Err(errors::value(format!(
                "fov {fov} must be between 0 and 179 degrees"
            )));
        }
        let orbit = Orbit {
            azimuth_deg: azimuth,
            elevation_deg: elevation,
            zoom,
            orthographic: ortho,
            fov_y_deg: fov,
            pan: [pan.0, pan.1],
        };
        Camera::orbit(&probe_volume(), &orbit, 1, 1).map_err(errors::core)?;
        Ok(PyCamera {
            view: View::Orbit(orbit),
        })
    }

    /// A camera at `eye` looking at `target` (world units). Perspective with vertical
    /// field of view `fov` degrees, or orthographic showing `ortho_height` world units
    /// vertically.
    #[staticmethod]
    #[pyo3(signature = (eye, target, up = (0.0, 0.0, 1.0), fov = 30.0, ortho_height = None))]
    fn look_at(
        eye: (f64, f64, f64),
        target: (f64, f64, f64),
        up: (f64, f64, f64),
        fov: f64,
        ortho_height: Option<f64>,
    ) -> PyResult<PyCamera> {
        let projection = match ortho_height {
            Some(h) => Projection::Orthographic { view_height: h },
            None => Projection::Perspective { fov_y_deg: fov },
        };
        let (eye, target, up) = (
            [eye.0, eye.1, eye.2],
            [target.0, target.1, target.2],
            [up.0, up.1, up.2],
        );
        Camera::look_at(
            Vec3::from(eye),
            Vec3::from(target),
            Vec3::from(up),
            projection,
            1,
            1,
        )
        .map_err(errors::core)?;
        Ok(PyCamera {
            view: View::LookAt {
                eye,
                target,
                up,
                projection,
            },
        })
    }

    /// World-space eye, target-direction and up of this view for `volume` at `size`.
    #[pyo3(signature = (volume, size = (512, 512)))]
    fn resolved(
        &self,
        volume: &crate::volume::PyVolume,
        size: (u32, u32),
    ) -> PyResult<std::collections::HashMap<&'static str, (f64, f64, f64)>> {
        let c = self.resolve(&volume.inner, size.0, size.1)?;
        let t = |v: Vec3| (v.x, v.y, v.z);
        Ok([
            ("eye", t(c.eye())),
            ("forward", t(c.forward())),
            ("up", t(c.up())),
            ("right", t(c.right())),
        ]
        .into_iter()
        .collect())
    }

    fn __repr__(&self) -> String {
        match &self.view {
            View::Orbit(o) => format!(
                "Camera.orbit(azimuth={}, elevation={}, zoom={}, ortho={}, fov={}, pan=({}, {}))",
                o.azimuth_deg,
                o.elevation_deg,
                o.zoom,
                if o.orthographic { "True" } else { "False" },
                o.fov_y_deg,
                o.pan[0],
                o.pan[1]
            ),
            View::LookAt {
                eye,
                target,
                up,
                projection,
            } => {
                let p = match projection {
                    Projection::Perspective { fov_y_deg } => format!("fov={fov_y_deg}"),
                    Projection::Orthographic { view_height } => {
                        format!("ortho_height={view_height}")
                    }
                };
                format!(
                    "Camera.look_at(eye={:?}, target={:?}, up={:?}, {p})",
                    eye, target, up
                )
            }
        }
    }
}
