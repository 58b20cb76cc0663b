//! Serves a built-in volume without the CLI: `cargo run -p volcast-view --example serve --
//! builtin:shepp-logan:128 [PORT]`. (`volcast view` is the real entry point.)

use std::sync::Arc;

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let spec = args
        .first()
        .cloned()
        .unwrap_or_else(|| "builtin:shepp-logan:128".into());
    let port = args.get(1).and_then(|p| p.parse().ok()).unwrap_or(0);
    let volume = match volcast::phantom::builtin(&spec) {
        Ok(v) => v,
        Err(e) => {
            eprintln!("error: {e}");
            std::process::exit(2);
        }
    };
    let mut config = volcast_view::ViewConfig::new(Arc::new(volume), &spec);
    config.port = port;
    if let Err(e) = volcast_view::serve(config, |addr| println!("listening on http://{addr}/")) {
        eprintln!("error: {e}");
        std::process::exit(1);
    }
}
