//! The messages between the page and the server, and their validation.
//!
//! Page → server: JSON text messages, `{"type": "render", ...}` (see [`RenderMsg`]).
//! Server → page: JSON text messages (`info`, `error`) and binary frame messages:
//! a 4-byte big-endian header length, the JSON [`FrameHeader`], then the encoded image.
//!
//! Every number from the page is checked (finite, in range) before it reaches the core,
//! and every size is bounded by [`Limits`], so no message makes the server allocate
//! without bound.

use serde::{Deserialize, Serialize};
use volcast::camera::Orbit;
use volcast::transfer::Domain;
use volcast::{presets, Mode, TransferFunction};

use crate::ServerError;

/// Bounds on what one request may ask for.
#[derive(Debug, Clone, PartialEq)]
pub struct Limits {
    /// Largest image side, in pixels.
    pub max_side: u32,
    /// Largest image area, in pixels.
    pub max_pixels: u64,
    /// Largest text message accepted, in bytes.
    pub max_message_bytes: usize,
    /// Most transfer-function control points in one request.
    pub max_tf_points: usize,
    /// Smallest sample step, in voxels (a smaller step multiplies the work per ray).
    pub min_step: f64,
    /// Largest sample step, in voxels.
    pub max_step: f64,
    /// Messages accepted per second and connection; the rest are dropped with an error.
    pub max_messages_per_sec: u32,
}

impl Default for Limits {
    fn default() -> Limits {
        Limits {
            max_side: 4096,
            max_pixels: 2048 * 2048,
            max_message_bytes: 64 * 1024,
            max_tf_points: 64,
            min_step: 0.1,
            max_step: 16.0,
            max_messages_per_sec: 400,
        }
    }
}

/// The camera as the page describes it (angles in degrees).
#[derive(Debug, Clone, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct CameraMsg {
    #[serde(default)]
    pub azimuth: f64,
    #[serde(default)]
    pub elevation: f64,
    #[serde(default = "one")]
    pub zoom: f64,
    #[serde(default)]
    pub pan: [f64; 2],
    #[serde(default)]
    pub orthographic: bool,
    #[serde(default = "thirty")]
    pub fov: f64,
}

fn one() -> f64 {
    1.0
}
fn thirty() -> f64 {
    30.0
}

impl Default for CameraMsg {
    fn default() -> CameraMsg {
        CameraMsg {
            azimuth: 0.0,
            elevation: 0.0,
            zoom: 1.0,
            pan: [0.0, 0.0],
            orthographic: false,
            fov: 30.0,
        }
    }
}

/// A transfer function sent by the page's editor.
#[derive(Debug, Clone, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct TfMsg {
    #[serde(default)]
    pub name: String,
    #[serde(default)]
    pub domain: Domain,
    pub points: Vec<[f64; 5]>,
}

/// Image format for frames.
#[derive(Debug, Clone, Copy, Deserialize, Serialize, PartialEq, Eq, Default)]
#[serde(rename_all = "lowercase")]
pub enum FormatChoice {
    /// JPEG for previews; for full frames PNG unless it is much larger than JPEG.
    #[default]
    Auto,
    Png,
    Jpeg,
}

/// What a render request is for.
#[derive(Debug, Clone, Copy, Deserialize, Serialize, PartialEq, Eq, Default)]
#[serde(rename_all = "lowercase")]
pub enum Purpose {
    /// Show it: previews while interacting, then the full-quality frame.
    #[default]
    View,
    /// Save it: one full-quality PNG, never reduced.
    Save,
}

/// `{"type": "render", ...}`: everything needed to render one view. Each request is
/// complete, so a newer one simply replaces an older one that was not rendered yet.
#[derive(Debug, Clone, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct RenderMsg {
    /// Echoed in the frame header so the page can match frames to requests.
    #[serde(default)]
    pub id: u64,
    pub width: u32,
    pub height: u32,
    #[serde(default)]
    pub camera: CameraMsg,
    /// `"dvr"`, `"mip"`, `"minip"`, `"average"` or `"iso"` (with `iso_value`).
    #[serde(default = "dvr")]
    pub mode: String,
    /// Value of the isosurface, in data units (mode `"iso"`).
    #[serde(default)]
    pub iso_value: Option<f64>,
    /// A named preset; ignored when `tf` is given.
    #[serde(default)]
    pub preset: Option<String>,
    #[serde(default)]
    pub tf: Option<TfMsg>,
    #[serde(default)]
    pub shading: bool,
    /// Sample step in voxels.
    #[serde(default = "one")]
    pub step: f64,
    /// `"reference" | "conventional" | "streaming"`; absent: the server's default.
    #[serde(default)]
    pub engine: Option<String>,
    /// Crop box: per axis `[lo, hi]` in [0, 1] of the volume's box.
    #[serde(default)]
    pub crop: Option<[[f64; 2]; 3]>,
    /// True while the user drags: previews only, the full frame once input pauses.
    #[serde(default)]
    pub interactive: bool,
    #[serde(default)]
    pub purpose: Purpose,
    #[serde(default)]
    pub format: FormatChoice,
    /// Frame-time budget for previews in milliseconds; absent: the server's default.
    #[serde(default)]
    pub budget_ms: Option<f64>,
    /// Background colour the frame is composited over, RGB in [0, 1].
    #[serde(default)]
    pub background: Option<[f64; 3]>,
}

fn dvr() -> String {
    "dvr".into()
}

/// Messages the page may send.
#[derive(Debug, Clone, Deserialize)]
#[serde(tag = "type", rename_all = "lowercase")]
pub enum ClientMsg {
    Render(Box<RenderMsg>),
    /// Asks for the `info` message again.
    Hello,
}

/// A request after validation: values the core accepts.
#[derive(Debug, Clone, PartialEq)]
pub struct RenderRequest {
    pub id: u64,
    pub width: u32,
    pub height: u32,
    pub orbit: Orbit,
    pub mode: Mode,
    pub tf: TransferFunction,
    /// Crop box, relative (see [`RenderMsg::crop`]).
    pub crop: Option<[[f64; 2]; 3]>,
    pub shading: bool,
    pub step: f64,
    pub engine: Option<volcast::EngineKind>,
    pub interactive: bool,
    pub purpose: Purpose,
    pub format: FormatChoice,
    pub budget_ms: Option<f64>,
    pub background: [f32; 3],
}

fn bad<T>(msg: String) -> Result<T, ServerError> {
    Err(ServerError::BadRequest(msg))
}

fn finite_in(name: &str, v: f64, lo: f64, hi: f64) -> Result<f64, ServerError> {
    if !v.is_finite() || v < lo || v > hi {
        return bad(format!("{name} = {v} must be a number in [{lo}, {hi}]"));
    }
    Ok(v)
}

/// Parses one text message.
pub fn parse(text: &str, limits: &Limits) -> Result<ClientMsg, ServerError> {
    if text.len() > limits.max_message_bytes {
        return bad(format!(
            "message of {} bytes is larger than the limit of {} bytes",
            text.len(),
            limits.max_message_bytes
        ));
    }
    serde_json::from_str(text).map_err(|e| ServerError::BadRequest(format!("bad message: {e}")))
}

impl RenderMsg {
    /// Checks every field and turns the message into a request the core accepts.
    /// Checks the request against `limits`; a preset name is looked up in `extra` (the
    /// server's own transfer functions) before the built-in presets.
    pub fn validate(
        &self,
        limits: &Limits,
        extra: &[TransferFunction],
    ) -> Result<RenderRequest, ServerError> {
        let (w, h) = (self.width, self.height);
        if w == 0 || h == 0 || w > limits.max_side || h > limits.max_side {
            return bad(format!(
                "image size {w}x{h} must be between 1 and {} on each side",
                limits.max_side
            ));
        }
        if w as u64 * h as u64 > limits.max_pixels {
            return bad(format!(
                "image size {w}x{h} has more than {} pixels",
                limits.max_pixels
            ));
        }
        let c = &self.camera;
        let orbit = Orbit {
            azimuth_deg: finite_in("camera.azimuth", c.azimuth, -1e6, 1e6)?,
            elevation_deg: finite_in("camera.elevation", c.elevation, -90.0, 90.0)?,
            zoom: finite_in("camera.zoom", c.zoom, 0.01, 100.0)?,
            orthographic: c.orthographic,
            fov_y_deg: finite_in("camera.fov", c.fov, 1.0, 120.0)?,
            pan: [
                finite_in("camera.pan[0]", c.pan[0], -10.0, 10.0)?,
                finite_in("camera.pan[1]", c.pan[1], -10.0, 10.0)?,
            ],
        };
        let mode = match self.mode.as_str() {
            "dvr" => Mode::Dvr,
            "mip" => Mode::Mip,
            "minip" => Mode::MinIp,
            "average" => Mode::Average,
            "iso" => match self.iso_value {
                Some(v) => Mode::Isosurface {
                    value: finite_in("iso_value", v, -1e30, 1e30)?,
                },
                None => return bad("mode iso needs an iso_value".into()),
            },
            other => {
                let shown: String = other.chars().take(32).collect();
                return bad(format!(
                    "unknown mode '{shown}' (use dvr, mip, minip, average or iso)"
                ));
            }
        };
        if let Some(c) = &self.crop {
            for (axis, r) in c.iter().enumerate() {
                let lo = finite_in("crop", r[0], 0.0, 1.0)?;
                let hi = finite_in("crop", r[1], 0.0, 1.0)?;
                if lo > hi {
                    return bad(format!("crop on axis {axis}: {lo} is above {hi}"));
                }
            }
        }
        let tf = match (&self.tf, &self.preset) {
            (Some(t), _) => {
                if t.points.len() > limits.max_tf_points {
                    return bad(format!(
                        "transfer function has {} points, more than the limit of {}",
                        t.points.len(),
                        limits.max_tf_points
                    ));
                }
                let name: String = t.name.chars().take(64).collect();
                TransferFunction::new(&name, t.domain, t.points.clone())
                    .map_err(|e| ServerError::BadRequest(e.to_string()))?
            }
            (None, Some(name)) => {
                let name: String = name.chars().take(64).collect();
                match extra.iter().find(|t| t.name == name) {
                    Some(t) => t.clone(),
                    None => presets::preset(&name)
                        .map_err(|e| ServerError::BadRequest(e.to_string()))?,
                }
            }
            (None, None) => return bad("a render request needs a preset or a tf".into()),
        };
        let step = finite_in("step", self.step, limits.min_step, limits.max_step)?;
        let engine = match &self.engine {
            None => None,
            Some(s) => Some(volcast::EngineKind::parse(s).ok_or_else(|| {
                let shown: String = s.chars().take(32).collect();
                ServerError::BadRequest(format!(
                    "unknown engine '{shown}' (use reference, conventional or streaming)"
                ))
            })?),
        };
        let budget_ms = match self.budget_ms {
            None => None,
            Some(b) => Some(finite_in("budget_ms", b, 1.0, 10_000.0)?),
        };
        let background = match self.background {
            None => [0.0; 3],
            Some(bg) => {
                let mut out = [0.0f32; 3];
                for (i, v) in bg.iter().enumerate() {
                    out[i] = finite_in("background", *v, 0.0, 1.0)? as f32;
                }
                out
            }
        };
        Ok(RenderRequest {
            id: self.id,
            width: w,
            height: h,
            orbit,
            mode,
            tf,
            crop: self.crop,
            shading: self.shading,
            step,
            engine,
            interactive: self.interactive,
            purpose: self.purpose,
            format: self.format,
            budget_ms,
            background,
        })
    }
}

/// Quality of a frame the server sends.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "lowercase")]
pub enum Quality {
    /// Reduced resolution or larger step, to keep within the frame-time budget.
    Preview,
    /// The requested resolution and step.
    Full,
    /// A full-quality PNG for saving.
    Save,
}

/// The JSON header of a binary frame message.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct FrameHeader {
    #[serde(rename = "type")]
    pub kind: String,
    pub id: u64,
    pub quality: Quality,
    /// Size of the encoded image (for previews smaller than requested).
    pub width: u32,
    pub height: u32,
    /// The size that was requested.
    pub request_width: u32,
    pub request_height: u32,
    /// "png" or "jpeg".
    pub format: String,
    /// Step actually used, in voxels.
    pub step: f64,
    pub render_ms: f64,
    pub encode_ms: f64,
    /// Time from the request's arrival to the frame being ready to send.
    pub latency_ms: f64,
    /// Requests replaced by newer ones before they were rendered, in this connection.
    pub superseded: u64,
    /// View renders of this connection stopped part-way because a newer request came.
    #[serde(default)]
    pub cancelled: u64,
    /// The engine's [`volcast::Stats`] of this frame.
    pub stats: serde_json::Value,
}

/// Splits a binary frame message into its header and image bytes.
pub fn split_frame(bytes: &[u8]) -> Option<(FrameHeader, &[u8])> {
    let n = u32::from_be_bytes(bytes.get(..4)?.try_into().ok()?) as usize;
    let header = serde_json::from_slice(bytes.get(4..4 + n)?).ok()?;
    Some((header, &bytes[4 + n..]))
}

/// Joins a header and image bytes into one binary frame message.
pub fn join_frame(header: &FrameHeader, image: &[u8]) -> Vec<u8> {
    let h = serde_json::to_vec(header).expect("a header always serialises");
    let mut out = Vec::with_capacity(4 + h.len() + image.len());
    out.extend_from_slice(&(h.len() as u32).to_be_bytes());
    out.extend_from_slice(&h);
    out.extend_from_slice(image);
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn msg(json: &str) -> Result<RenderRequest, ServerError> {
        match parse(json, &Limits::default())? {
            ClientMsg::Render(r) => r.validate(&Limits::default(), &[]),
            ClientMsg::Hello => panic!("not a render"),
        }
    }

    #[test]
    fn a_complete_request_validates() {
        let r = msg(
            r#"{"type":"render","id":7,"width":64,"height":32,"preset":"grayscale",
            "camera":{"azimuth":30,"elevation":10,"zoom":1.5,"pan":[0.1,0]},"step":0.5}"#,
        )
        .unwrap();
        assert_eq!((r.id, r.width, r.height), (7, 64, 32));
        assert_eq!(r.orbit.azimuth_deg, 30.0);
        assert_eq!(r.orbit.zoom, 1.5);
        assert_eq!(r.step, 0.5);
        assert_eq!(r.mode, Mode::Dvr);
        assert_eq!(r.tf.name, "grayscale");
        let r = msg(
            r#"{"type":"render","width":8,"height":8,"preset":"grayscale","mode":"iso",
            "iso_value":100,"crop":[[0,0.5],[0.25,1],[0,1]]}"#,
        )
        .unwrap();
        assert_eq!(r.mode, Mode::Isosurface { value: 100.0 });
        assert_eq!(r.crop, Some([[0.0, 0.5], [0.25, 1.0], [0.0, 1.0]]));
    }

    #[test]
    fn hostile_values_are_refused_with_a_reason() {
        let cases = [
            (
                r#"{"type":"render","width":0,"height":5,"preset":"grayscale"}"#,
                "image size",
            ),
            (
                r#"{"type":"render","width":100000,"height":5,"preset":"grayscale"}"#,
                "image size",
            ),
            (
                r#"{"type":"render","width":4096,"height":4096,"preset":"grayscale"}"#,
                "more than 4194304 pixels",
            ),
            (
                r#"{"type":"render","width":9,"height":5,"preset":"grayscale","camera":{"zoom":1e308}}"#,
                "camera.zoom",
            ),
            (
                r#"{"type":"render","width":9,"height":5,"preset":"grayscale","camera":{"azimuth":1e400}}"#,
                "bad message",
            ),
            (
                r#"{"type":"render","width":9,"height":5,"preset":"grayscale","step":0.0001}"#,
                "step",
            ),
            (
                r#"{"type":"render","width":9,"height":5,"preset":"nope"}"#,
                "unknown preset",
            ),
            (
                r#"{"type":"render","width":9,"height":5,"preset":"grayscale","mode":"iso"}"#,
                "needs an iso_value",
            ),
            (
                r#"{"type":"render","width":9,"height":5,"preset":"grayscale","crop":[[0,1],[0.6,0.2],[0,1]]}"#,
                "crop on axis 1",
            ),
            (
                r#"{"type":"render","width":9,"height":5,"preset":"grayscale","crop":[[0,1],[0,1],[0,7]]}"#,
                "crop",
            ),
            (
                r#"{"type":"render","width":9,"height":5,"preset":"grayscale","engine":"warp"}"#,
                "unknown engine",
            ),
            (
                r#"{"type":"render","width":9,"height":5,"tf":{"points":[[0,2,0,0,0]]}}"#,
                "colour and opacity",
            ),
            (
                r#"{"type":"render","width":9,"height":5}"#,
                "needs a preset",
            ),
            (
                r#"{"type":"render","width":-1,"height":5,"preset":"grayscale"}"#,
                "bad message",
            ),
            (
                r#"{"type":"render","width":9,"height":5,"preset":"grayscale","surprise":1}"#,
                "unknown field",
            ),
            (r#"{"type":"explode"}"#, "bad message"),
            ("[1,2,3", "bad message"),
            ("NaN", "bad message"),
        ];
        for (json, needle) in cases {
            let e = msg(json).expect_err(json).to_string();
            assert!(e.contains(needle), "{json}: {e}");
        }
    }

    #[test]
    fn too_many_points_and_too_long_messages_are_refused() {
        let pts: Vec<String> = (0..65).map(|i| format!("[{i},0,0,0,0]")).collect();
        let json = format!(
            r#"{{"type":"render","width":9,"height":5,"tf":{{"points":[{}]}}}}"#,
            pts.join(",")
        );
        assert!(msg(&json).unwrap_err().to_string().contains("65 points"));
        let long = format!(r#"{{"type":"hello","x":"{}"}}"#, "a".repeat(70_000));
        assert!(msg(&long)
            .unwrap_err()
            .to_string()
            .contains("larger than the limit"));
    }

    #[test]
    fn frames_round_trip() {
        let h = FrameHeader {
            kind: "frame".into(),
            id: 3,
            quality: Quality::Full,
            width: 2,
            height: 1,
            request_width: 2,
            request_height: 1,
            format: "png".into(),
            step: 1.0,
            render_ms: 1.5,
            encode_ms: 0.5,
            latency_ms: 2.0,
            superseded: 0,
            cancelled: 1,
            stats: serde_json::json!({"engine": "reference"}),
        };
        let bytes = join_frame(&h, &[1, 2, 3]);
        let (h2, img) = split_frame(&bytes).unwrap();
        assert_eq!(h2, h);
        assert_eq!(img, &[1, 2, 3]);
        assert!(split_frame(&[0, 0, 0, 99, 1]).is_none());
    }
}
