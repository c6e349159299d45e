//! Cryptomatte read back from a rendered EXR as a compositor would: ids
//! from the header's manifest, each object's matte summed over the ranks.

mod common;

use std::collections::BTreeMap;

use vkmarch::cryptomatte;
use vkmarch::film::{Aov, AovSet};
use vkmarch::job::RenderRequest;

const SCENE: &str = "version = 1\n[render]\nwidth = 40\nheight = 30\nmax_steps = 128\n\
    [camera]\ntype = \"look-at\"\nposition = [2.0, 2.5, -5.0]\ntarget = [0.0, 0.5, 0.0]\nfov = 40.0\n\
    [shading]\nmodel = \"normals\"\n\
    [object]\ntype = \"union\"\nchildren = [\
    { type = \"plane\", name = \"floor\", normal = [0.0, 1.0, 0.0], offset = 0.0 }, \
    { type = \"sphere\", name = \"ball\", radius = 0.8, center = [-0.6, 0.8, 0.0] }, \
    { type = \"box\", name = \"crate\", size = [1.0, 1.0, 1.0], center = [0.9, 0.5, 0.3] }]\n";

/// Object name to hex id, as the header's manifest holds them.
type Manifest = BTreeMap<String, String>;
/// Every channel of a file by name.
type Channels = BTreeMap<String, Vec<f32>>;

/// (manifest, channels) of the file `spp` renders.
fn render(spp: u32, name: &str) -> Option<(Manifest, Channels)> {
    render_file(spp, name).map(|(manifest, channels, _)| (manifest, channels))
}

/// As `render`, with the file's path.
fn render_file(spp: u32, name: &str) -> Option<(Manifest, Channels, std::path::PathBuf)> {
    let mut session = common::session()?;
    let dir = common::scratch_dir(name);
    let scene = common::scene_from(SCENE)
        .with_values(&[("render.spp", spp.into())])
        .unwrap();
    let request = RenderRequest::new(
        scene,
        AovSet::new([Aov::Beauty, Aov::Object, Aov::Cryptomatte]),
        dir.join("matte.exr"),
    );
    session.render_to_files(&request).unwrap();
    common::assert_validation_clean(&session);
    let image = common::read_exr(&request.exr);
    let layer = &image.layer_data[0];
    let text = |field: &str| common::cryptomatte_attribute(layer, field);
    assert_eq!(text("name"), "CryptoObject");
    assert_eq!(text("hash"), "MurmurHash3_32");
    assert_eq!(text("conversion"), "uint32_to_float32");
    let manifest: Manifest = serde_json::from_str(&text("manifest")).unwrap();
    let channels = common::channels_by_name(layer);
    Some((manifest, channels, request.exr))
}

/// Each object's matte: the coverage of every rank whose id is its hash.
fn mattes(manifest: &Manifest, channels: &Channels) -> Channels {
    let pixels = channels["A"].len();
    manifest
        .iter()
        .map(|(name, hex)| {
            let id = f32::from_bits(u32::from_str_radix(hex, 16).unwrap());
            let mut matte = vec![0.0f32; pixels];
            for layer in ["CryptoObject00", "CryptoObject01", "CryptoObject02"] {
                for (id_channel, coverage) in [("R", "G"), ("B", "A")] {
                    let ids = &channels[&format!("{layer}.{id_channel}")];
                    let coverages = &channels[&format!("{layer}.{coverage}")];
                    for i in 0..pixels {
                        if ids[i] == id {
                            matte[i] += coverages[i];
                        }
                    }
                }
            }
            (name.clone(), matte)
        })
        .collect()
}

#[test]
fn one_sample_mattes_are_the_object_ids() {
    let Some((manifest, channels)) = render(1, "crypto-1") else {
        return;
    };
    assert_eq!(
        manifest.keys().collect::<Vec<_>>(),
        ["ball", "crate", "floor"]
    );
    assert_eq!(
        manifest["ball"],
        format!("{:08x}", cryptomatte::name_hash("ball"))
    );
    let object = &channels["object.Y"];
    for (index, name) in ["floor", "ball", "crate"].iter().enumerate() {
        let matte = &mattes(&manifest, &channels)[*name];
        let pixels = matte.iter().filter(|m| **m == 1.0).count();
        assert!(pixels > 20, "{name}: {pixels} pixels");
        for i in 0..matte.len() {
            assert_eq!(
                matte[i],
                if object[i] == index as f32 { 1.0 } else { 0.0 },
                "{name} at {i}"
            );
        }
    }
}

#[test]
fn supersampled_mattes_rank_by_coverage_and_sum_to_alpha() {
    let Some((manifest, channels)) = render(16, "crypto-16") else {
        return;
    };
    let mattes = mattes(&manifest, &channels);
    let alpha = &channels["A"];
    let mut edges = 0;
    for i in 0..alpha.len() {
        let sum: f32 = mattes.values().map(|m| m[i]).sum();
        assert!(
            (sum - alpha[i]).abs() < 1e-4,
            "pixel {i}: {sum} vs {}",
            alpha[i]
        );
        if mattes.values().filter(|m| m[i] > 0.0 && m[i] < 1.0).count() >= 2 {
            edges += 1;
        }
        let ranks: Vec<f32> = [
            "CryptoObject00.G",
            "CryptoObject00.A",
            "CryptoObject01.G",
            "CryptoObject01.A",
        ]
        .iter()
        .map(|c| channels[*c][i])
        .collect();
        assert!(
            ranks.windows(2).all(|w| w[0] >= w[1]),
            "pixel {i}: {ranks:?}"
        );
    }
    assert!(edges >= 10, "{edges} pixels shared by two objects");
}

#[test]
fn gpu_and_cpu_rank_the_same_objects() {
    let Some(mut session) = common::session() else {
        return;
    };
    let scene = common::scene_from(SCENE)
        .with_values(&[("render.spp", 9.into())])
        .unwrap();
    let (gpu, cpu) = common::render_both(&mut session, &scene);
    let names: Vec<&str> = Aov::Cryptomatte.channels().to_vec();
    assert!(common::agreement(&gpu, &cpu, &names, 1e-3) >= 0.99);
    common::assert_validation_clean(&session);
}

/// `inspect` reads the Cryptomatte as a compositor would: each id as hex
/// with its name from the manifest, the pixels where it is rank 0 and its
/// coverage, and the id channels as ids, not as floats.
#[test]
fn inspect_lists_each_object_of_the_manifest_with_its_id_and_pixels() {
    let Some((_, channels, exr)) = render_file(1, "crypto-inspect") else {
        return;
    };
    let report = vkmarch::output::inspect(&exr).unwrap().report;
    assert!(
        report.contains("cryptomatte CryptoObject (key ")
            && report.contains(
                ", MurmurHash3_32, uint32_to_float32): 6 rank(s), 3 object(s) in the manifest"
            ),
        "{report}"
    );
    let object = &channels["object.Y"];
    for (index, name) in ["floor", "ball", "crate"].iter().enumerate() {
        let pixels = object.iter().filter(|o| **o == index as f32).count();
        let line = format!(
            "  {:08x} {name:<20} {pixels} px as rank 0, coverage {pixels} px",
            cryptomatte::name_hash(name)
        );
        assert!(report.contains(&line), "{line:?} in {report}");
    }
    assert!(
        report.contains("CryptoObject00.R   float 3 distinct id(s)"),
        "{report}"
    );
    assert!(report.contains("zips compression"), "{report}");
}
