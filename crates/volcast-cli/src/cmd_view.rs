//! `volcast view`: the interactive viewer in the browser (crate `volcast-view`).

use std::net::IpAddr;
use std::sync::Arc;

use anyhow::{anyhow, bail, Result};
use clap::Args;

use crate::args::{default_tf_for, EngineArgs, VolumeArgs, DEFAULT_INPUT};

#[derive(Args, Debug)]
pub struct ViewArgs {
    /// A volume file, or builtin:shepp-logan[:N] / builtin:marschner-lobb[:N].
    /// Default: the built-in Shepp–Logan phantom.
    pub input: Option<String>,
    #[command(flatten)]
    pub volume: VolumeArgs,
    /// Address to listen on. The default reaches only this machine; any other address
    /// lets others on the network use the viewer (it has no authentication).
    #[arg(long, default_value = "127.0.0.1")]
    pub host: String,
    /// Port to listen on; 0 picks a free one.
    #[arg(long, default_value_t = 8080)]
    pub port: u16,
    /// Transfer function the page starts with: a preset name (`volcast tf list`) or a
    /// JSON file (then offered first in the page's list, by its name). Default: the
    /// preset named after the file, else grayscale.
    #[arg(long)]
    pub tf: Option<String>,
    /// Frame-time budget while interacting, in milliseconds: previews are rendered at
    /// reduced resolution (or a larger step) to fit it.
    #[arg(long, default_value_t = 50.0)]
    pub budget_ms: f64,
    /// Largest image side a page may ask for.
    #[arg(long, default_value_t = 4096)]
    pub max_side: u32,
    #[command(flatten)]
    pub engine: EngineArgs,
}

pub fn run(a: ViewArgs) -> Result<i32> {
    let input = a.input.clone().unwrap_or_else(|| DEFAULT_INPUT.to_string());
    let host: IpAddr = if a.host == "localhost" {
        IpAddr::from([127, 0, 0, 1])
    } else {
        a.host.parse().map_err(|_| {
            anyhow!(
                "--host '{}' must be an IP address such as 127.0.0.1 (default) or 0.0.0.0",
                a.host
            )
        })?
    };
    if !(a.budget_ms.is_finite() && (1.0..=10_000.0).contains(&a.budget_ms)) {
        bail!("--budget-ms {} must be between 1 and 10000", a.budget_ms);
    }
    if !(16..=volcast::camera::MAX_IMAGE_SIDE).contains(&a.max_side) {
        bail!(
            "--max-side {} must be between 16 and {}",
            a.max_side,
            volcast::camera::MAX_IMAGE_SIDE
        );
    }
    let spec =
        a.tf.clone()
            .unwrap_or_else(|| default_tf_for(&input).to_string());
    // A preset by name, else a transfer-function file (with the same errors as render).
    let extra = match volcast::presets::preset(&spec) {
        Ok(_) => None,
        Err(_) => Some(volcast_io::load_transfer_function(&spec)?),
    };
    let options = a.engine.options()?;
    let loaded = a.volume.load(&input)?;
    // The page shows the file's name, not where it lives.
    let name = if input.starts_with("builtin:") {
        input.clone()
    } else {
        std::path::Path::new(&input)
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_else(|| input.clone())
    };
    // Stored as `render` stores it (bricks unless --layout says otherwise).
    let volume = a.engine.store(loaded.volume, &input)?;
    let mut config = volcast_view::ViewConfig::new(Arc::new(volume), &name);
    config.host = host;
    config.port = a.port;
    config.budget_ms = a.budget_ms;
    config.options = options;
    config.default_preset = match extra {
        Some(mut tf) => {
            if tf.name.trim().is_empty() {
                // The page lists transfer functions by name.
                tf.name = std::path::Path::new(&spec)
                    .file_stem()
                    .map(|n| n.to_string_lossy().into_owned())
                    .unwrap_or_else(|| spec.clone());
            }
            let name = tf.name.clone();
            config.extra_presets.push(tf);
            name
        }
        None => spec,
    };
    config.limits.max_side = a.max_side;
    volcast_view::serve(config, |addr| {
        println!("volcast view: open http://{addr}/ in a browser (Ctrl-C stops)");
    })?;
    Ok(0)
}
