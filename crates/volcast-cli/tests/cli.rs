//! The `volcast` binary end to end: default render, `info` on real data, and bad input
//! (exit code 2, one clear message, no output file left behind).

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn volcast(args: &[&str], dir: &Path) -> Output {
    Command::new(env!("CARGO_BIN_EXE_volcast"))
        .args(args)
        .current_dir(dir)
        .output()
        .expect("volcast runs")
}

fn shared_data() -> Option<PathBuf> {
    let p = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data");
    if p.is_dir() {
        Some(p.canonicalize().unwrap())
    } else {
        eprintln!("skipping: ../shared/data is absent");
        None
    }
}

fn png_pixels(path: &Path) -> Vec<u8> {
    volcast_io::read_png_rgba8(path).unwrap().2
}

#[test]
fn default_render_writes_a_non_uniform_png() {
    let dir = tempfile::tempdir().unwrap();
    let out = volcast(&["render", "--size", "96x80"], dir.path());
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        stdout.contains("volcast.png"),
        "says where it wrote: {stdout}"
    );
    let (w, h, px) = volcast_io::read_png_rgba8(&dir.path().join("volcast.png")).unwrap();
    assert_eq!((w, h), (96, 80));
    let first = &px[0..4];
    let distinct = px.chunks_exact(4).filter(|p| p != &first).count();
    assert!(
        distinct > 500,
        "image is nearly uniform: {distinct} pixels differ"
    );
}

#[test]
fn render_is_deterministic_and_honours_flags() {
    let dir = tempfile::tempdir().unwrap();
    let args = [
        "render",
        "builtin:marschner-lobb:24",
        "--size",
        "32x32",
        "--azimuth",
        "30",
        "--elevation",
        "-20",
        "--tf",
        "grayscale",
        "--mode",
        "mip",
        "--ortho",
    ];
    let mut a = args.to_vec();
    a.extend(["-o", "a.png"]);
    let mut b = args.to_vec();
    b.extend(["-o", "b.png", "--threads", "1"]);
    assert!(volcast(&a, dir.path()).status.success());
    assert!(volcast(&b, dir.path()).status.success());
    assert_eq!(
        png_pixels(&dir.path().join("a.png")),
        png_pixels(&dir.path().join("b.png"))
    );
    let cmp = volcast(&["compare", "a.png", "b.png"], dir.path());
    assert!(String::from_utf8_lossy(&cmp.stdout).contains("max_channel_error 0"));
}

#[test]
fn info_reports_the_engine_dataset() {
    let Some(data) = shared_data() else { return };
    let path = data.join("paper/engine_256x256x128_uint8.raw");
    let out = volcast(&["info", path.to_str().unwrap()], Path::new("."));
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(text.contains("256x256x128"), "{text}");
    assert!(text.contains("uint8"), "{text}");
    // The true extremes, read straight from the bytes.
    let bytes = std::fs::read(&path).unwrap();
    let (lo, hi) = (bytes.iter().min().unwrap(), bytes.iter().max().unwrap());
    assert!(text.contains(&format!("range      {lo} .. {hi}")), "{text}");
}

#[test]
fn raw_files_are_memory_mapped_unless_told_not_to() {
    let dir = tempfile::tempdir().unwrap();
    let raw = dir.path().join("ramp_16x8x4_uint8.raw");
    std::fs::write(
        &raw,
        (0..512u32).map(|i| (i % 256) as u8).collect::<Vec<u8>>(),
    )
    .unwrap();
    let info = |extra: &[&str]| {
        let mut args = vec!["info", raw.to_str().unwrap()];
        args.extend_from_slice(extra);
        let out = volcast(&args, dir.path());
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        String::from_utf8_lossy(&out.stdout).to_string()
    };
    let mapped = info(&[]);
    let read = info(&["--no-mmap"]);
    if cfg!(target_endian = "little") {
        assert!(mapped.contains("note       memory-mapped"), "{mapped}");
    }
    assert!(!read.contains("memory-mapped"), "{read}");
    // Apart from that note the two reports agree, and so do the renders.
    let strip = |t: &str| {
        t.lines()
            .filter(|l| !l.contains("memory-mapped"))
            .collect::<Vec<_>>()
            .join("\n")
    };
    assert_eq!(strip(&mapped), strip(&read));
    for (flag, png) in [(None, "m.png"), (Some("--no-mmap"), "r.png")] {
        let mut args = vec![
            "render",
            raw.to_str().unwrap(),
            "--size",
            "40x32",
            "-o",
            png,
        ];
        args.extend(flag);
        let out = volcast(&args, dir.path());
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
    }
    assert_eq!(
        png_pixels(&dir.path().join("m.png")),
        png_pixels(&dir.path().join("r.png"))
    );
}

#[test]
fn info_and_render_open_a_zipped_dicom_series() {
    let Some(data) = shared_data() else { return };
    let zip = data.join("formats/dicom-small/DICOM_Stack__data.zip");
    if !zip.exists() {
        eprintln!("skipping: {} is absent", zip.display());
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let out = volcast(&["info", zip.to_str().unwrap()], dir.path());
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(text.contains("512x512x3"), "{text}");
    assert!(text.contains("zip archive"), "{text}");
    let out = volcast(
        &[
            "render",
            zip.to_str().unwrap(),
            "--size",
            "48x48",
            "-o",
            "z.png",
        ],
        dir.path(),
    );
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(dir.path().join("z.png").exists());
}

/// Runs a failing command: exit code 2, a message containing `needle`, no output file.
#[test]
fn every_layout_renders_the_same_picture() {
    let dir = tempfile::tempdir().unwrap();
    let base = [
        "render",
        "builtin:shepp-logan:40",
        "--size",
        "48x40",
        "--azimuth",
        "25",
        "--elevation",
        "35",
        "--shading",
    ];
    let mut pictures = vec![];
    for (i, extra) in [
        &[][..],
        &["--layout", "linear"],
        &["--layout", "bricked", "--brick-size", "8"],
        &["--layout", "bricks", "--brick-size", "16"],
    ]
    .iter()
    .enumerate()
    {
        let name = format!("{i}.png");
        let mut a = base.to_vec();
        a.extend(["-o", &name]);
        a.extend(extra.iter());
        let out = volcast(&a, dir.path());
        assert!(
            out.status.success(),
            "{extra:?}: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        pictures.push(png_pixels(&dir.path().join(&name)));
    }
    assert!(pictures[0].iter().any(|&b| b != pictures[0][0]));
    for p in &pictures[1..] {
        assert!(p == &pictures[0], "a layout changed the picture");
    }
}

fn fails_cleanly(args: &[&str], needle: &str) {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("short_4x4x4_uint8.raw"), [0u8; 10]).unwrap();
    let out = volcast(args, dir.path());
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{args:?}: {err}");
    assert!(
        err.contains(needle),
        "{args:?}: expected '{needle}' in: {err}"
    );
    assert!(!err.contains("panicked"), "{err}");
    let left: Vec<_> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name().into_string().unwrap())
        .filter(|n| n != "short_4x4x4_uint8.raw")
        .collect();
    assert!(left.is_empty(), "{args:?} left files behind: {left:?}");
}

#[test]
fn bad_input_is_refused_with_exit_code_2() {
    fails_cleanly(&["render", "missing.raw"], "missing.raw: no such file");
    fails_cleanly(
        &["render", "short_4x4x4_uint8.raw"],
        "holds 10 bytes but 4x4x4 uint8 needs 64",
    );
    fails_cleanly(
        &["render", "short_4x4x4_uint8.raw", "--type", "complex"],
        "--type 'complex' is unknown",
    );
    fails_cleanly(&["render", "--tf", "nonesuch"], "unknown preset 'nonesuch'");
    fails_cleanly(&["render", "--size", "0x10"], "--size 0x10");
    fails_cleanly(&["render", "--size", "100000x100000"], "between 1 and");
    fails_cleanly(&["render", "--size", "huge"], "--size 'huge'");
    fails_cleanly(&["render", "--azimuth", "NaN"], "--azimuth NaN");
    fails_cleanly(&["render", "--zoom", "inf"], "--zoom inf");
    fails_cleanly(&["render", "--step", "0"], "--step 0");
    fails_cleanly(&["render", "--mode", "xray"], "--mode 'xray'");
    fails_cleanly(&["render", "--engine", "gpu"], "--engine 'gpu'");
    fails_cleanly(
        &["render", "--threads", "0"],
        "--threads must be at least 1",
    );
    fails_cleanly(&["render", "builtin:teapot"], "unknown built-in volume");
    fails_cleanly(
        &["render", "--window", "40"],
        "--window '40' must be CENTER,WIDTH",
    );
    fails_cleanly(&["render", "--window", "40,-5"], "width positive");
    fails_cleanly(&["render", "--mode", "iso:abc"], "--mode 'iso:abc'");
    fails_cleanly(&["render", "--crop", "1:2,3"], "--crop '1:2,3'");
    fails_cleanly(&["render", "--crop", "5:1,0:9,0:9"], "lo <= hi");
    fails_cleanly(&["render", "--clip", "0,0,0"], "normal must not be zero");
    fails_cleanly(
        &["render", "--approximation", "maybe"],
        "--approximation 'maybe'",
    );
    fails_cleanly(&["render", "--layout", "tiles"], "--layout 'tiles'");
    fails_cleanly(
        &["render", "--size", "8x8", "--brick-size", "3"],
        "--brick-size 3 must be between 4 and 256",
    );
    fails_cleanly(&["info", "missing.nii"], "missing.nii: no such file");
    // An output folder that does not exist: the error names the file, nothing is left.
    fails_cleanly(
        &["render", "--size", "8x8", "-o", "no/such/dir/x.png"],
        "x.png",
    );
}

#[test]
fn modes_crop_and_clip_change_the_picture() {
    let dir = tempfile::tempdir().unwrap();
    let base = [
        "render",
        "builtin:shepp-logan:32",
        "--size",
        "32x32",
        "--tf",
        "grayscale",
    ];
    let run = |extra: &[&str], out: &str| {
        let mut a = base.to_vec();
        a.extend_from_slice(extra);
        a.extend(["-o", out]);
        let o = volcast(&a, dir.path());
        assert!(
            o.status.success(),
            "{extra:?}: {}",
            String::from_utf8_lossy(&o.stderr)
        );
        png_pixels(&dir.path().join(out))
    };
    let mip = run(&["--mode", "mip"], "mip.png");
    let avg = run(&["--mode", "average"], "avg.png");
    let iso = run(&["--mode", "iso:200"], "iso.png");
    let cropped = run(&["--mode", "mip", "--crop", "0:31,0:31,0:10"], "crop.png");
    let clipped = run(&["--mode", "mip", "--clip", "0,0,1,-0.2"], "clip.png");
    assert_ne!(mip, avg);
    assert_ne!(mip, iso);
    assert_ne!(mip, cropped);
    assert_ne!(mip, clipped);
    // The top rows show the top of the head in the full MIP but nothing once the top is
    // cut away.
    let top_row = |px: &[u8]| {
        px[4 * 32 * 10..4 * 32 * 11]
            .chunks_exact(4)
            .map(|p| p[0] as u32)
            .sum::<u32>()
    };
    assert!(top_row(&mip) > 0 && top_row(&cropped) == 0 && top_row(&clipped) == 0);
}

#[test]
fn orbit_writes_a_sequence_and_an_animation() {
    let dir = tempfile::tempdir().unwrap();
    let out = volcast(
        &[
            "orbit",
            "builtin:shepp-logan:32",
            "--size",
            "24x24",
            "--frames",
            "4",
            "--out-dir",
            "turn",
        ],
        dir.path(),
    );
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let turn = dir.path().join("turn");
    let first = png_pixels(&turn.join("frame_0000.png"));
    let second = png_pixels(&turn.join("frame_0001.png"));
    assert_ne!(first, second, "a quarter turn changes the image");
    assert!(turn.join("frame_0003.png").exists() && !turn.join("frame_0004.png").exists());
    let file = std::fs::File::open(turn.join("turntable.png")).unwrap();
    let reader = png::Decoder::new(std::io::BufReader::new(file))
        .read_info()
        .unwrap();
    let actl = reader.info().animation_control.expect("an animated PNG");
    assert_eq!(actl.num_frames, 4);
    fails_cleanly(&["orbit", "--frames", "0"], "--frames 0");
}

#[test]
fn fetch_downloads_from_a_loopback_mirror_and_verifies() {
    let Some(data) = shared_data() else { return };
    let paper = data.join("paper");
    // A loopback HTTP server over a copy of the collection's files.
    let listener = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    let port = listener.local_addr().unwrap().port();
    drop(listener);
    let Ok(mut server) = Command::new("python3")
        .args([
            "-m",
            "http.server",
            &port.to_string(),
            "--bind",
            "127.0.0.1",
        ])
        .current_dir(&paper)
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
    else {
        eprintln!("skipping: python3 is not available for the loopback server");
        return;
    };
    let base = format!("http://127.0.0.1:{port}/");
    let dir = tempfile::tempdir().unwrap();
    let args = [
        "fetch",
        "fuel",
        "--cache",
        "cache",
        "--base-url",
        base.as_str(),
    ];
    let mut out = volcast(&args, dir.path());
    for _ in 0..50 {
        if out.status.success() {
            break;
        }
        std::thread::sleep(std::time::Duration::from_millis(100)); // server still starting
        out = volcast(&args, dir.path());
    }
    let again = volcast(&args, dir.path());
    let unknown = volcast(&["fetch", "teapot", "--cache", "cache"], dir.path());
    server.kill().ok();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(String::from_utf8_lossy(&out.stdout).contains("sha512 verified"));
    let got = std::fs::read(dir.path().join("cache/fuel_64x64x64_uint8.raw")).unwrap();
    assert_eq!(
        got,
        std::fs::read(paper.join("fuel_64x64x64_uint8.raw")).unwrap()
    );
    assert!(String::from_utf8_lossy(&again.stdout).contains("already in the cache"));
    assert_eq!(unknown.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&unknown.stderr).contains("unknown dataset"));
}

#[test]
fn view_refuses_a_bad_transfer_function_before_serving() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("broken.json"), "{ not json").unwrap();
    for (tf, says) in [
        ("missing.json", "missing.json"),
        ("broken.json", "broken.json"),
        ("no-such-preset", "no-such-preset"),
    ] {
        // Port 0 would serve if the arguments were good; each must fail first.
        let out = volcast(&["view", "--tf", tf, "--port", "0"], dir.path());
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "--tf {tf}: {err}");
        assert!(err.contains(says), "--tf {tf}: the message names it: {err}");
    }
}
