//! The documentation's examples are real: every TOML example of README.md and
//! docs/scene-format.md, and every scene in examples/, loads and compiles.

use std::path::Path;

use vkmarch::scene::{Format, Scene};

fn repo(path: &str) -> std::path::PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join(path)
}

/// Loads and compiles every ```toml block of `doc`; returns how many.
fn check_examples(doc: &str) -> usize {
    let doc = std::fs::read_to_string(repo(doc)).unwrap();
    let mut count = 0;
    for block in doc.split("```toml\n").skip(1) {
        let block = block.split("```").next().unwrap();
        let text = if block.starts_with("[object]") {
            format!("version = 1\n{block}")
        } else {
            block.to_owned()
        };
        let scene = Scene::parse_in(
            &text,
            "docs/scene-format.md",
            Format::Toml,
            &repo("examples"),
        )
        .unwrap_or_else(|err| panic!("{err}\n{text}"));
        vkmarch::assembly::compile(&scene).unwrap_or_else(|err| panic!("{err}\n{text}"));
        count += 1;
    }
    count
}

#[test]
fn every_scene_format_example_compiles() {
    let count = check_examples("docs/scene-format.md");
    assert!(count >= 44, "only {count} examples found");
}

#[test]
fn every_readme_example_compiles() {
    assert_eq!(check_examples("README.md"), 1);
}

#[test]
fn every_example_scene_compiles() {
    let mut count = 0;
    for dir in ["examples", "examples/seed"] {
        for entry in std::fs::read_dir(repo(dir)).unwrap() {
            let path = entry.unwrap().path();
            if matches!(
                path.extension().and_then(|e| e.to_str()),
                Some("toml" | "json")
            ) {
                let scene = Scene::load(&path).unwrap_or_else(|err| panic!("{err}"));
                vkmarch::assembly::compile(&scene)
                    .unwrap_or_else(|err| panic!("{}: {err}", path.display()));
                count += 1;
            }
        }
    }
    assert!(count >= 14, "{count}");
}

/// The AOV table (docs/outputs.md) names every AOV with the channels the
/// files carry.
#[test]
fn readme_aov_table_matches_the_channels() {
    use vkmarch::film::{Aov, MissValue};
    let readme = std::fs::read_to_string(repo("docs/outputs.md")).unwrap();
    let table = readme
        .split("| `--aov` | EXR channels |")
        .nth(1)
        .expect("the AOV table");
    let mut rows = std::collections::BTreeMap::new();
    let mut marked_default = Vec::new();
    for line in table.lines().skip(2).take_while(|l| l.starts_with("| `")) {
        let cells: Vec<&str> = line.split(" | ").collect();
        let name = cells[0]
            .trim_start_matches("| `")
            .split('`')
            .next()
            .unwrap();
        let miss = cells[3].trim_end_matches(" |").to_owned();
        rows.insert(name.to_owned(), (cells[1].replace('`', ""), miss));
        if cells[0].ends_with("(default)") {
            marked_default.push(name.to_owned());
        }
    }
    // "(default)" marks exactly the set a render writes without --aov.
    let defaults: Vec<String> = vkmarch::film::AovSet::defaults()
        .iter()
        .map(|aov| aov.name().to_owned())
        .collect();
    assert_eq!(marked_default, defaults);
    for aov in Aov::ALL {
        let (listed, miss) = rows
            .get(aov.name())
            .unwrap_or_else(|| panic!("README's AOV table lacks {aov}"));
        // The miss column against the table's fill: "same" for the march's
        // own value (termination's lists its codes instead), the fill in
        // each channel (cryptomatte's per rank), or where the value comes from.
        match aov.spec().miss {
            MissValue::Traced if aov == Aov::Termination => {
                assert!(miss.starts_with("0 = "), "{aov}: {miss}")
            }
            MissValue::Traced => assert!(miss.starts_with("same"), "{aov}: {miss}"),
            MissValue::Fill(fill) => {
                let values: Vec<f32> = miss.split(", ").map(|v| v.parse().unwrap()).collect();
                let width = if aov == Aov::Cryptomatte {
                    2
                } else {
                    aov.channels().len()
                };
                assert_eq!(values, vec![fill; width], "{aov}: {miss}");
            }
            MissValue::MissDepth => {
                assert!(miss.starts_with("`render.miss_depth`"), "{aov}: {miss}")
            }
            MissValue::Background => {
                assert!(miss.starts_with("a drawn background"), "{aov}: {miss}")
            }
        }
        let channels = aov.channels();
        if aov == Aov::Cryptomatte {
            assert_eq!(listed, "CryptoObject00..02 .R .G .B .A");
            assert_eq!(channels.len(), 12);
            assert!(channels.iter().all(|c| c.starts_with("CryptoObject0")));
        } else {
            assert_eq!(listed, &channels.join(" "), "{aov}");
        }
    }
    assert_eq!(rows.len(), Aov::ALL.len());
}

#[test]
fn the_views_are_one_list_in_the_readme_help_and_errors() {
    use vkmarch::output::views::{view_names, PNG_VIEWS};
    let readme = std::fs::read_to_string(repo("docs/outputs.md")).unwrap();
    let table = readme
        .split("<!-- views -->")
        .nth(1)
        .and_then(|rest| rest.split("<!-- /views -->").next())
        .expect("docs/outputs.md has the views table");
    let listed: Vec<&str> = table
        .lines()
        .filter_map(|line| line.strip_prefix("| `"))
        .filter_map(|line| line.split('`').next())
        .collect();
    let names: Vec<&str> = PNG_VIEWS.iter().map(|v| v.aov.name()).collect();
    assert_eq!(listed, names);
    let help = std::process::Command::new(env!("CARGO_BIN_EXE_vkmarch"))
        .args(["render", "--help"])
        .output()
        .unwrap();
    let help = String::from_utf8(help.stdout).unwrap();
    assert!(
        help.contains(&format!("(the beauty is --png): {}", view_names())),
        "{help}"
    );
    let error = vkmarch::output::views::parse_view("bogus")
        .unwrap_err()
        .to_string();
    assert!(
        error.contains(&format!("the views are: {} (", view_names())),
        "{error}"
    );
}
