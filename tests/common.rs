use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use medrob::model::Model;
use medrob::output::report::Report;
use medrob::run::{RunOptions, run};

/// The repository root.
pub fn root() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

/// A shipped scene.
pub fn scene_path(name: &str) -> PathBuf {
    root().join("scenes").join(name)
}

/// Loads a shipped scene with overrides, panicking with the full message on error.
pub fn load(name: &str, overrides: &[&str]) -> Model {
    let o: Vec<String> = overrides.iter().map(|s| s.to_string()).collect();
    match medrob::scene::load(&scene_path(name), &o) {
        Ok(m) => m,
        Err(e) => panic!("{e}"),
    }
}

/// Runs a model headless without recording.
pub fn run_model(model: &Model) -> Report {
    run(model.clone(), &RunOptions::default()).expect("run")
}

/// A metric of a report (panics if absent or NaN).
pub fn metric(r: &Report, name: &str) -> f64 {
    r.metrics.get(name).copied().flatten().unwrap_or_else(|| {
        panic!(
            "metric {name} missing in {:?}",
            r.metrics.keys().collect::<Vec<_>>()
        )
    })
}

/// Runs the medrob binary.
pub fn medrob(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_medrob"))
        .args(args)
        .current_dir(root())
        .output()
        .expect("spawn medrob")
}

/// A fresh temporary directory for one test.
pub fn temp_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("medrob-test-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).expect("temp dir");
    d
}

/// Checks an `.rrd` file as `rerun rrd verify` does: every message decodes, the file ends
/// with rerun's footer, each store has exactly one manifest, and the manifest lists every
/// chunk of its store with the byte span of that chunk's message in the file.
pub fn verify_rrd(rrd: &Path) {
    use rerun::external::re_log_encoding::{
        Decodable as _, DecoderApp, MessageHeader, MessageKind,
    };
    use rerun::log::LogMsg;
    use std::collections::{BTreeMap, BTreeSet};
    let bytes = std::fs::read(rrd).unwrap_or_else(|e| panic!("{}: {e}", rrd.display()));
    let mut decoder = DecoderApp::decode_lazy(std::io::BufReader::new(&bytes[..]));
    let mut chunks: BTreeMap<String, BTreeSet<String>> = BTreeMap::new();
    for msg in &mut decoder {
        let msg: LogMsg = msg.unwrap_or_else(|e| panic!("{}: a message: {e}", rrd.display()));
        if let LogMsg::ArrowMsg(store, arrow) = &msg {
            chunks
                .entry(format!("{store:?}"))
                .or_default()
                .insert(rerun::log::ChunkId::from_tuid(arrow.chunk_id).to_string());
        }
    }
    let manifests = decoder
        .rrd_manifests()
        .unwrap_or_else(|e| panic!("{}: the footer does not decode: {e}", rrd.display()));
    assert!(
        !manifests.is_empty(),
        "{}: Missing RRD footer / no RRD manifests",
        rrd.display()
    );
    let mut seen = BTreeSet::new();
    for m in &manifests {
        let store = format!("{:?}", m.store_id);
        assert!(
            seen.insert(store.clone()),
            "{}: more than one manifest for {store}",
            rrd.display()
        );
        let ids = m.col_chunk_id().expect("manifest chunk ids");
        let offsets = m.col_chunk_byte_offset().expect("manifest offsets");
        let sizes = m.col_chunk_byte_size().expect("manifest sizes");
        let listed: BTreeSet<String> = ids.map(|c| c.to_string()).collect();
        assert_eq!(
            Some(&listed),
            chunks.get(&store).or(Some(&BTreeSet::new())),
            "{}: the manifest of {store} does not list the store's chunks",
            rrd.display()
        );
        for (offset, size) in offsets.zip(sizes) {
            let (offset, size) = (offset as usize, size as usize);
            let h = MessageHeader::ENCODED_SIZE_BYTES;
            assert!(
                offset >= h && offset + size <= bytes.len(),
                "{}: a chunk's span {offset}+{size} is outside the file",
                rrd.display()
            );
            let header = MessageHeader::from_rrd_bytes(&bytes[offset - h..offset])
                .expect("a message header before each chunk");
            assert!(
                header.kind == MessageKind::ArrowMsg && header.len as usize == size,
                "{}: the manifest's span {offset}+{size} is not one chunk message ({header:?})",
                rrd.display()
            );
        }
    }
    for store in chunks.keys() {
        assert!(
            seen.contains(store),
            "{}: {store} has no manifest",
            rrd.display()
        );
    }
}

/// Every store of an `.rrd` file, after [`verify_rrd`].
pub fn rrd_stores(rrd: &Path) -> std::collections::BTreeMap<rerun::StoreId, rerun::ChunkStore> {
    verify_rrd(rrd);
    let mut file = std::fs::File::open(rrd).expect("rrd written");
    rerun::ChunkStore::from_rrd_reader(&rerun::ChunkStoreConfig::DEFAULT, &mut file)
        .expect("rrd decodes")
        .into_iter()
        .collect()
}

/// The recording store of an `.rrd` file, after [`verify_rrd`].
pub fn rrd_recording(rrd: &Path) -> rerun::ChunkStore {
    rrd_stores(rrd)
        .into_iter()
        .find(|(id, _)| id.kind() == rerun::StoreKind::Recording)
        .map(|(_, s)| s)
        .expect("a recording store")
}

/// The metrics of the expectations a run failed, in the scene's order.
pub fn failed(r: &Report) -> Vec<String> {
    r.expectations
        .iter()
        .filter(|e| !e.passed)
        .map(|e| e.metric.clone())
        .collect()
}
