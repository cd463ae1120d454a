//! Resumable Monte Carlo renders (issue 11): the accumulation (per-pixel
//! sums and sums of squares, `render/accumulate.rs`) is written every N
//! seconds at a pass boundary, where every pixel has the same samples, and
//! `--resume` loads it and goes on from the next sample index.
//!
//! Because each pass adds its samples to a pixel's sums one after the
//! other in sample order (wos.comp, pt.comp), and every sample's random
//! numbers depend only on (seed, pixel, sample index), a render resumed
//! from a checkpoint at spp k adds exactly the floats, in exactly the order,
//! an uninterrupted one does: the image is bit-identical (tests/it/checkpoint.rs
//! kills a render with SIGKILL to show it).
//!
//! Files, next to the output `OUT`:
//! - `OUT.ckpt.a` / `OUT.ckpt.b`: the data, two slots used in turn, each
//!   `FLOWMCCK`, format, width, height, spp, the sums (f32 LE, rgba per
//!   pixel), the sums of squares (f32 LE), and an FNV-1a checksum of all of
//!   it;
//! - `OUT.ckpt.json`: the sidecar (scene hash, seed, spp done, flowmc
//!   version, device, which slot holds the data and its checksum).
//!
//! A new checkpoint goes into the slot the sidecar does not name, then the
//! sidecar is replaced by rename: that rename is the commit, so a kill at
//! any moment leaves the last complete checkpoint readable.
//!
//! The scene hash is the job's render key (keys.rs: everything that decides
//! the accumulation); the data's checksum is FNV-1a too.

use std::io::Write;
use std::path::{Path, PathBuf};

use crate::Error;
use crate::keys::Fnv;

const MAGIC: &[u8; 8] = b"FLOWMCCK";
/// Layout version of the data file and sidecar.
pub(crate) const FORMAT: u32 = 1;
const HEADER_BYTES: usize = 8 + 4 * 4;

/// The sidecar, `OUT.ckpt.json`.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Sidecar {
    pub format: u32,
    pub flowmc_version: String,
    /// The job's render key (`keys::JobKeys::render`), hex.
    pub scene_hash: String,
    /// The scene file (for people; the hash decides).
    pub scene: String,
    pub method: String,
    pub seed: u32,
    pub size: [u32; 2],
    pub spp_done: u32,
    pub device: String,
    pub driver: String,
    pub backend: String,
    /// The data file's name (in the sidecar's folder) and its checksum, hex.
    pub data: String,
    pub data_checksum: String,
    /// Seconds since the Unix epoch.
    pub written_unix_s: u64,
}

/// What a job must match to resume from a checkpoint.
#[derive(Clone, Debug, PartialEq)]
pub struct Identity {
    pub scene_hash: u64,
    pub scene: String,
    pub method: String,
    pub seed: u32,
    pub size: [u32; 2],
    pub device: String,
    pub driver: String,
    pub backend: String,
}

/// The accumulation at a pass boundary.
#[derive(Clone, Debug, PartialEq)]
pub struct State {
    pub spp: u32,
    pub sums: Vec<[f32; 4]>,
    pub sums2: Vec<f32>,
}

/// The sidecar's path for an output.
pub fn sidecar_path(output: &Path) -> PathBuf {
    with_suffix(output, ".ckpt.json")
}

fn slot_path(output: &Path, slot: char) -> PathBuf {
    with_suffix(output, &format!(".ckpt.{slot}"))
}

fn with_suffix(path: &Path, suffix: &str) -> PathBuf {
    let mut s = path.as_os_str().to_owned();
    s.push(suffix);
    PathBuf::from(s)
}

/// Writes and reads the checkpoints of one output.
pub struct Checkpointer {
    output: PathBuf,
    identity: Identity,
    /// The slot the sidecar names now.
    current: Option<char>,
}

impl Checkpointer {
    pub fn new(output: &Path, identity: Identity) -> Checkpointer {
        let current = read_sidecar(&sidecar_path(output)).ok().and_then(|s| s.data.chars().last());
        Checkpointer { output: output.to_owned(), identity, current }
    }

    /// Writes `state` as the new checkpoint (atomically, see the module doc).
    pub fn write(&mut self, state: &State) -> Result<(), Error> {
        let [w, h] = self.identity.size;
        let n = w as usize * h as usize;
        if state.sums.len() != n || state.sums2.len() != n {
            return Err(Error::Input(format!("checkpoint of {} pixels for a {w}x{h} image", state.sums.len())));
        }
        let slot = if self.current == Some('a') { 'b' } else { 'a' };
        let data_path = slot_path(&self.output, slot);
        let mut bytes = Vec::with_capacity(HEADER_BYTES + n * 20 + 8);
        bytes.extend_from_slice(MAGIC);
        for v in [FORMAT, w, h, state.spp] {
            bytes.extend_from_slice(&v.to_le_bytes());
        }
        for p in &state.sums {
            for c in p {
                bytes.extend_from_slice(&c.to_le_bytes());
            }
        }
        for q in &state.sums2 {
            bytes.extend_from_slice(&q.to_le_bytes());
        }
        let checksum = Fnv::of(&bytes);
        bytes.extend_from_slice(&checksum.to_le_bytes());
        crate::output::write_atomic(&data_path, |f| f.write_all(&bytes).map_err(|e| ("checkpoint", e.to_string())))?;
        let id = &self.identity;
        let sidecar = Sidecar {
            format: FORMAT,
            flowmc_version: env!("CARGO_PKG_VERSION").to_owned(),
            scene_hash: format!("{:016x}", id.scene_hash),
            scene: id.scene.clone(),
            method: id.method.clone(),
            seed: id.seed,
            size: id.size,
            spp_done: state.spp,
            device: id.device.clone(),
            driver: id.driver.clone(),
            backend: id.backend.clone(),
            data: data_path.file_name().map(|f| f.to_string_lossy().into_owned()).unwrap_or_default(),
            data_checksum: format!("{checksum:016x}"),
            written_unix_s: std::time::SystemTime::now()
                .duration_since(std::time::UNIX_EPOCH)
                .map(|d| d.as_secs())
                .unwrap_or(0),
        };
        let text = serde_json::to_string_pretty(&sidecar).map_err(|e| Error::Internal(format!("JSON: {e}")))?;
        crate::output::write_atomic(&sidecar_path(&self.output), |f| {
            f.write_all(text.as_bytes()).and_then(|_| f.write_all(b"\n")).map_err(|e| ("JSON", e.to_string()))
        })?;
        self.current = Some(slot);
        Ok(())
    }

    /// The checkpoint to resume from: `None` where there is none; an error
    /// where it is unreadable, corrupt, or from another scene, seed, method,
    /// size or flowmc version. A checkpoint from another device is taken
    /// (the image is as correct, but not bit-identical to one device's):
    /// the warning says so.
    pub fn load(&self) -> Result<Option<(State, Option<String>)>, Error> {
        let side = sidecar_path(&self.output);
        if !side.exists() {
            return Ok(None);
        }
        let s = read_sidecar(&side)?;
        let bad = |m: String| Error::Input(format!("{}: {m}", side.display()));
        let id = &self.identity;
        if s.format != FORMAT {
            return Err(bad(format!("checkpoint format {} (this flowmc reads {FORMAT})", s.format)));
        }
        let version = env!("CARGO_PKG_VERSION");
        if s.flowmc_version != version {
            return Err(bad(format!(
                "checkpoint written by flowmc {}, this is flowmc {version}: it cannot resume it (delete it, or \
                 render without --resume)",
                s.flowmc_version
            )));
        }
        if s.method != id.method {
            return Err(bad(format!("checkpoint of a {} render, this is {}", s.method, id.method)));
        }
        if s.seed != id.seed {
            return Err(bad(format!("checkpoint made with seed {}, this job's seed is {}", s.seed, id.seed)));
        }
        if s.size != id.size {
            return Err(bad(format!(
                "checkpoint of a {}x{} image, this job's is {}x{}",
                s.size[0], s.size[1], id.size[0], id.size[1]
            )));
        }
        if s.scene_hash != format!("{:016x}", id.scene_hash) {
            return Err(bad(format!(
                "checkpoint of another scene ({}, hash {}; this job's is {:016x}): its field, streamlines, settings \
                 or size differ",
                s.scene, s.scene_hash, id.scene_hash
            )));
        }
        let dir = side.parent().map(Path::to_path_buf).unwrap_or_default();
        if s.data.contains('/') || s.data.contains('\\') || s.data.is_empty() {
            return Err(bad(format!("bad data file name {:?}", s.data)));
        }
        let data_path = dir.join(&s.data);
        let bytes = std::fs::read(&data_path)
            .map_err(|e| Error::Input(format!("{}: cannot read checkpoint data: {e}", data_path.display())))?;
        let state = parse_data(&bytes, id.size, &s)
            .map_err(|m| Error::Input(format!("{}: corrupt checkpoint: {m}", data_path.display())))?;
        let warning = (s.device != id.device || s.driver != id.driver || s.backend != id.backend).then(|| {
            format!(
                "{}: resuming a checkpoint made on {} ({}, {}) on {} ({}, {}): the image is as correct, but not \
                 bit-identical to a render on one device",
                side.display(),
                s.device,
                s.driver,
                s.backend,
                id.device,
                id.driver,
                id.backend
            )
        });
        Ok(Some((state, warning)))
    }

    /// Removes the checkpoint files (a render that finished without
    /// `--checkpoint`, or `--force` in a batch).
    pub fn remove(output: &Path) {
        for p in [sidecar_path(output), slot_path(output, 'a'), slot_path(output, 'b')] {
            let _ = std::fs::remove_file(p);
        }
    }
}

fn read_sidecar(path: &Path) -> Result<Sidecar, Error> {
    let text = std::fs::read_to_string(path)
        .map_err(|e| Error::Input(format!("{}: cannot read checkpoint: {e}", path.display())))?;
    serde_json::from_str(&text).map_err(|e| {
        Error::Input(format!("{}: corrupt checkpoint sidecar: {}", path.display(), e.to_string().replace('\n', " ")))
    })
}

fn parse_data(bytes: &[u8], size: [u32; 2], side: &Sidecar) -> Result<State, String> {
    let n = size[0] as usize * size[1] as usize;
    let want = HEADER_BYTES + n * 20 + 8;
    if bytes.len() != want {
        return Err(format!("{} bytes, a {}x{} checkpoint has {want}", bytes.len(), size[0], size[1]));
    }
    if &bytes[..8] != MAGIC {
        return Err("not a flowmc checkpoint (bad magic)".into());
    }
    let (body, tail) = bytes.split_at(want - 8);
    let stored = u64::from_le_bytes(tail.try_into().map_err(|_| "short checksum")?);
    if Fnv::of(body) != stored || format!("{stored:016x}") != side.data_checksum {
        return Err("checksum mismatch (the file is damaged or belongs to another sidecar)".into());
    }
    let word = |i: usize| u32::from_le_bytes(body[8 + 4 * i..12 + 4 * i].try_into().unwrap_or_default());
    if word(0) != FORMAT || word(1) != size[0] || word(2) != size[1] {
        return Err(format!("header says format {} and {}x{}", word(0), word(1), word(2)));
    }
    let spp = word(3);
    if spp != side.spp_done {
        return Err(format!("holds {spp} spp, the sidecar says {}", side.spp_done));
    }
    let floats: Vec<f32> =
        body[HEADER_BYTES..].chunks_exact(4).map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]])).collect();
    let (s, q) = floats.split_at(n * 4);
    let sums: Vec<[f32; 4]> = s.chunks_exact(4).map(|c| [c[0], c[1], c[2], c[3]]).collect();
    if sums.iter().any(|p| p[3] != spp as f32) {
        return Err(format!("its sample counts are not all {spp}"));
    }
    Ok(State { spp, sums, sums2: q.to_vec() })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn identity() -> Identity {
        Identity {
            scene_hash: 42,
            scene: "s.toml".into(),
            method: "wos".into(),
            seed: 7,
            size: [3, 2],
            device: "dev".into(),
            driver: "drv".into(),
            backend: "bvh".into(),
        }
    }

    fn state(spp: u32) -> State {
        State { spp, sums: vec![[0.5, 0.25, 1.0, spp as f32]; 6], sums2: (0..6).map(|i| i as f32).collect() }
    }

    #[test]
    fn round_trip_alternates_slots_and_refuses_mismatches() {
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path().join("img.exr");
        let mut c = Checkpointer::new(&out, identity());
        assert!(c.load().unwrap().is_none());
        c.write(&state(16)).unwrap();
        c.write(&state(48)).unwrap();
        assert!(dir.path().join("img.exr.ckpt.a").exists() && dir.path().join("img.exr.ckpt.b").exists());
        let (s, warn) = c.load().unwrap().unwrap();
        assert_eq!(s, state(48));
        assert!(warn.is_none());
        // A new writer goes on with the other slot.
        let mut c2 = Checkpointer::new(&out, identity());
        c2.write(&state(64)).unwrap();
        assert_eq!(c2.load().unwrap().unwrap().0.spp, 64);

        for (what, id) in [
            ("seed", Identity { seed: 8, ..identity() }),
            ("another scene", Identity { scene_hash: 43, ..identity() }),
            ("image", Identity { size: [2, 3], ..identity() }),
            ("render", Identity { method: "pt".into(), ..identity() }),
        ] {
            let e = Checkpointer::new(&out, id).load().unwrap_err().to_string();
            assert!(e.contains(what) && e.contains("img.exr.ckpt.json"), "{e}");
        }
        let warn =
            Checkpointer::new(&out, Identity { device: "other".into(), ..identity() }).load().unwrap().unwrap().1;
        assert!(warn.unwrap().contains("not bit-identical"));

        // A damaged data file is refused.
        let side = read_sidecar(&sidecar_path(&out)).unwrap();
        let data = dir.path().join(&side.data);
        let mut bytes = std::fs::read(&data).unwrap();
        bytes[HEADER_BYTES + 3] ^= 1;
        std::fs::write(&data, &bytes).unwrap();
        let e = c2.load().unwrap_err().to_string();
        assert!(e.contains("checksum"), "{e}");
        std::fs::write(&data, &bytes[..10]).unwrap();
        assert!(c2.load().unwrap_err().to_string().contains("bytes"));
        std::fs::write(sidecar_path(&out), "{ not json").unwrap();
        assert!(c2.load().unwrap_err().to_string().contains("corrupt checkpoint sidecar"));
        Checkpointer::remove(&out);
        assert!(std::fs::read_dir(dir.path()).unwrap().next().is_none());
    }

    #[test]
    fn fnv_known_values() {
        assert_eq!(Fnv::of(b""), 0xcbf2_9ce4_8422_2325);
        assert_eq!(Fnv::of(b"a"), 0xaf63_dc4c_8601_ec8c);
    }
}
