//! `volcast fetch NAME`: downloads an Open SciVis dataset into a cache folder, checking its
//! size and SHA-512 against a built-in table. A download goes to `NAME.part` beside the
//! final file; an interrupted one is resumed with an HTTP range request; a file whose size
//! or digest is wrong is deleted and reported. Only a verified file gets its final name.

use std::fs::OpenOptions;
use std::io::{Read, Write};
use std::path::{Path, PathBuf};
use std::time::Duration;

use sha2::{Digest, Sha512};

use crate::IoError;

/// One downloadable dataset.
#[derive(Debug, Clone, PartialEq)]
pub struct Dataset {
    pub name: &'static str,
    /// The file name in the cache, in the Open SciVis convention (dims and type in it).
    pub file_name: &'static str,
    pub url: &'static str,
    pub size: u64,
    /// Lower-case hex SHA-512 of the whole file.
    pub sha512: &'static str,
    pub description: &'static str,
}

macro_rules! scivis {
    ($name:literal, $file:literal, $size:expr, $sha:literal, $desc:literal) => {
        Dataset {
            name: $name,
            file_name: $file,
            url: concat!(
                "http://klacansky.com/open-scivis-datasets/",
                $name,
                "/",
                $file
            ),
            size: $size,
            sha512: $sha,
            description: $desc,
        }
    };
}

/// The built-in table: sizes follow from the dims in the names; the digests are those the
/// collection publishes (engine, aneurism, fuel, neghip, nucleon and tooth were also
/// checked against local copies).
pub const DATASETS: &[Dataset] = &[
    scivis!("engine", "engine_256x256x128_uint8.raw", 256 * 256 * 128,
        "f17228483b1b5edb90146eac90ba979531629a2880d9e7a0493a98290da8af6ac2cf80f2c567a3d08695dc7dd854916c861dad8856b2d5721501954e913de13f",
        "CT of two cylinders of an engine block (General Electric)"),
    scivis!("aneurism", "aneurism_256x256x256_uint8.raw", 256 * 256 * 256,
        "31f1232cbf75b0182f172375e46cc57fe013c0edaae292f2358e2477052ca974faae92efd803a2d229172b851b5ddaa461129872b89bd6ce45d43bfe595eed43",
        "rotational angiography of a head with an aneurism (Philips Research Hamburg)"),
    scivis!("foot", "foot_256x256x256_uint8.raw", 256 * 256 * 256,
        "56a73bd1f694a09809688f5b0bbf0dfff0ef3e853a34c60c4d51bef02dd96fbfe5191f47c7762bdf7caab6f9a22f1d0e830652779f87c70cc519f345221edd0e",
        "rotational C-arm X-ray of a human foot (Philips Research Hamburg)"),
    scivis!("fuel", "fuel_64x64x64_uint8.raw", 64 * 64 * 64,
        "77fdd7c657da1946bafc84e88c6b8a03ae104a79a5bdec3c7db9257480ef4bf72551a08d22fd237c8e387dd2571b575f1a1a11f5f32b1fa4d4ef385d9fe1d613",
        "simulation of fuel injection into a combustion chamber (SFB 382)"),
    scivis!("bonsai", "bonsai_256x256x256_uint8.raw", 256 * 256 * 256,
        "b34156a0ffc80ffaf84d069f3d05a40fdd999a35f05492829a2b0c13403a3147e73712b1d10c2cc34da66a59540a1632dae6adc96f3ebf3efa5d4d6c10598997",
        "CT of a bonsai tree (S. Roettger, VIS, University of Stuttgart)"),
    scivis!("skull", "skull_256x256x256_uint8.raw", 256 * 256 * 256,
        "6b31b8c3c056e4fca2c908c8feffe1ad4872e1201feafe136ed22178d2593f549c4a8328b2f6ec7d7855271f28f7a4981ffae8ced9ff21df11652abe7c0766bc",
        "rotational C-arm X-ray of a skull phantom (Siemens Medical Solutions)"),
    scivis!("neghip", "neghip_64x64x64_uint8.raw", 64 * 64 * 64,
        "d00f95d1f4cb1da2f3260a722059527ace73514cd57e1c31b6724d18468fd81002f5da704a0c3c7ccf06a329a975dede38cfacf13387dea9ffd8d7542cae62d0",
        "negative potential of a high-density protein (VolVis)"),
    scivis!("nucleon", "nucleon_41x41x41_uint8.raw", 41 * 41 * 41,
        "5703198390210caac5a9aaa51cfffd822bbf1835cb40bb183cfd946dd1d4c0f0b72030431c5eed1eb9a30eaaaeb48b00cb97ba3a50b01367c90e00b9ecf00210",
        "two-body distribution probability of a nucleon (SFB 382)"),
    scivis!("tooth", "tooth_103x94x161_uint8.raw", 103 * 94 * 161,
        "5ee3d77ae951e129d29062a4fd4d8730fd8670bdaf4d01ddf907848072180cbfea8ab897880147d2a79dc7f1d1806a34b32853074eca88f6758e01382469f9f6",
        "CT of a tooth (VolVis)"),
];

/// Looks a dataset up by name.
pub fn dataset(name: &str) -> Option<&'static Dataset> {
    DATASETS.iter().find(|d| d.name.eq_ignore_ascii_case(name))
}

/// The cache folder: `$VOLCAST_CACHE`, else `$XDG_CACHE_HOME/volcast`, else
/// `~/.cache/volcast`, else `./volcast-cache`.
pub fn default_cache_dir() -> PathBuf {
    if let Some(d) = std::env::var_os("VOLCAST_CACHE").filter(|d| !d.is_empty()) {
        return PathBuf::from(d);
    }
    if let Some(d) = std::env::var_os("XDG_CACHE_HOME").filter(|d| !d.is_empty()) {
        return PathBuf::from(d).join("volcast");
    }
    if let Some(h) = std::env::var_os("HOME").filter(|d| !d.is_empty()) {
        return PathBuf::from(h).join(".cache").join("volcast");
    }
    PathBuf::from("volcast-cache")
}

/// How to fetch.
#[derive(Default)]
pub struct FetchOptions<'a> {
    /// Replaces the URL's folder (`http://host/path/`) with this one, e.g. a mirror or a
    /// test server: the file is fetched from `base_url + file_name`.
    pub base_url: Option<String>,
    /// Called with (bytes so far, total) as the download proceeds.
    pub progress: Option<&'a mut dyn FnMut(u64, u64)>,
    /// Re-check the digest of a file already in the cache (default: trust size only).
    pub verify_cached: bool,
}

/// What `fetch` did.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Fetched {
    /// The file was in the cache already.
    Cached(PathBuf),
    /// The file was downloaded (`resumed_from` > 0 when a partial download was continued).
    Downloaded { path: PathBuf, resumed_from: u64 },
}

impl Fetched {
    pub fn path(&self) -> &Path {
        match self {
            Fetched::Cached(p) => p,
            Fetched::Downloaded { path, .. } => path,
        }
    }
}

fn sha512_file(path: &Path) -> Result<String, IoError> {
    let mut f = std::fs::File::open(path).map_err(|e| IoError::os(path, e))?;
    let mut h = Sha512::new();
    let mut buf = vec![0u8; 1 << 16];
    loop {
        let n = f.read(&mut buf).map_err(|e| IoError::os(path, e))?;
        if n == 0 {
            break;
        }
        h.update(&buf[..n]);
    }
    Ok(hex(&h.finalize()))
}

fn hex(b: &[u8]) -> String {
    b.iter().map(|x| format!("{x:02x}")).collect()
}

/// Fetches dataset `name` of the built-in table into `cache_dir`.
pub fn fetch(name: &str, cache_dir: &Path, options: FetchOptions) -> Result<Fetched, IoError> {
    let d = dataset(name).ok_or_else(|| {
        let names: Vec<&str> = DATASETS.iter().map(|d| d.name).collect();
        IoError::invalid(
            name,
            format!("unknown dataset; known: {}", names.join(", ")),
        )
    })?;
    fetch_dataset(d, cache_dir, options)
}

/// Fetches any dataset description (the table's, or a test's).
pub fn fetch_dataset(
    d: &Dataset,
    cache_dir: &Path,
    mut options: FetchOptions,
) -> Result<Fetched, IoError> {
    std::fs::create_dir_all(cache_dir).map_err(|e| IoError::os(cache_dir, e))?;
    let final_path = cache_dir.join(d.file_name);
    let part = cache_dir.join(format!("{}.part", d.file_name));
    if let Ok(m) = std::fs::metadata(&final_path) {
        if m.len() == d.size && (!options.verify_cached || sha512_file(&final_path)? == d.sha512) {
            return Ok(Fetched::Cached(final_path));
        }
        // A wrong file under the final name: set it aside and download again.
        std::fs::remove_file(&final_path).map_err(|e| IoError::os(&final_path, e))?;
    }
    let url = match &options.base_url {
        Some(b) => format!("{}/{}", b.trim_end_matches('/'), d.file_name),
        None => d.url.to_string(),
    };
    let mut have = std::fs::metadata(&part).map(|m| m.len()).unwrap_or(0);
    if have > d.size {
        std::fs::remove_file(&part).map_err(|e| IoError::os(&part, e))?;
        have = 0;
    }
    let resumed_from = have;
    if have < d.size {
        download(&url, &part, have, d.size, &mut options)?;
    }
    // Verify; a bad file is removed so that the next try starts clean.
    let len = std::fs::metadata(&part)
        .map_err(|e| IoError::os(&part, e))?
        .len();
    if len != d.size {
        let _ = std::fs::remove_file(&part);
        return Err(IoError::invalid(
            &url,
            format!("download is {len} bytes, {} expected; removed", d.size),
        ));
    }
    let digest = sha512_file(&part)?;
    if digest != d.sha512 {
        let _ = std::fs::remove_file(&part);
        return Err(IoError::invalid(
            &url,
            format!(
                "SHA-512 mismatch (got {}…, expected {}…); the download was removed",
                &digest[..16],
                &d.sha512[..16.min(d.sha512.len())]
            ),
        ));
    }
    std::fs::rename(&part, &final_path).map_err(|e| IoError::os(&final_path, e))?;
    Ok(Fetched::Downloaded {
        path: final_path,
        resumed_from,
    })
}

fn download(
    url: &str,
    part: &Path,
    have: u64,
    size: u64,
    options: &mut FetchOptions,
) -> Result<(), IoError> {
    let agent = ureq::AgentBuilder::new()
        .timeout_connect(Duration::from_secs(20))
        .timeout_read(Duration::from_secs(60))
        .build();
    let mut req = agent.get(url);
    if have > 0 {
        req = req.set("Range", &format!("bytes={have}-"));
    }
    let resp = req
        .call()
        .map_err(|e| IoError::invalid(url, format!("download failed: {e}")))?;
    let (mut file, mut got) = match (resp.status(), have) {
        (206, h) if h > 0 => {
            // The server must continue exactly where the partial file ends.
            let ok = resp
                .header("Content-Range")
                .and_then(|r| r.strip_prefix("bytes "))
                .and_then(|r| r.split('-').next())
                .and_then(|s| s.trim().parse::<u64>().ok())
                == Some(h);
            if !ok {
                return Err(IoError::invalid(
                    url,
                    "server answered the range request with the wrong range",
                ));
            }
            let f = OpenOptions::new()
                .append(true)
                .open(part)
                .map_err(|e| IoError::os(part, e))?;
            (f, h)
        }
        (200, _) => (
            std::fs::File::create(part).map_err(|e| IoError::os(part, e))?,
            0,
        ),
        (s, _) => return Err(IoError::invalid(url, format!("server answered HTTP {s}"))),
    };
    // Never write more than the dataset's size: a server sending more is wrong.
    let mut body = resp.into_reader().take(size - got + 1);
    let mut buf = vec![0u8; 1 << 16];
    loop {
        let n = match body.read(&mut buf) {
            Ok(0) => break,
            Ok(n) => n,
            Err(e) => {
                let _ = file.flush();
                return Err(IoError::invalid(
                    url,
                    format!("download interrupted after {got} of {size} bytes ({e}); run again to resume"),
                ));
            }
        };
        file.write_all(&buf[..n])
            .map_err(|e| IoError::os(part, e))?;
        got += n as u64;
        if let Some(p) = options.progress.as_mut() {
            p(got.min(size), size);
        }
    }
    file.sync_all().map_err(|e| IoError::os(part, e))?;
    if got < size {
        return Err(IoError::invalid(
            url,
            format!("download ended after {got} of {size} bytes; run again to resume"),
        ));
    }
    Ok(())
}
