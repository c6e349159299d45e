//! SPIR-V read back (`render --spirv`): a module the renderer runs as it is,
//! so it is parsed and validated by naga first, to refuse a file that is
//! not SPIR-V or not valid before the driver sees it, and to reflect the
//! interface the renderer checks against what it binds.

use naga::valid::{Capabilities, ValidationFlags, Validator};

use super::{Compiled, ShaderError};

/// The first word of every SPIR-V module (section 2.3 of the specification).
const MAGIC: u32 = 0x0723_0203;

/// Reads `bytes` (the file `file`) as a SPIR-V module, in either byte
/// order; the words kept are the file's own.
pub fn load(bytes: &[u8], file: &str) -> Result<Compiled, ShaderError> {
    let fail = |message: String| ShaderError::in_file(file, message);
    if !bytes.len().is_multiple_of(4) || bytes.len() < 20 {
        return Err(fail(format!(
            "{} bytes is not a SPIR-V module (a header of 5 words, then whole 4-byte words)",
            bytes.len()
        )));
    }
    let little: Vec<u32> = bytes
        .chunks_exact(4)
        .map(|word| u32::from_le_bytes(word.try_into().expect("chunks of 4")))
        .collect();
    let words = match little[0] {
        MAGIC => little,
        swapped if swapped.swap_bytes() == MAGIC => {
            little.into_iter().map(u32::swap_bytes).collect()
        }
        other => {
            return Err(fail(format!(
                "not SPIR-V: the first word is {other:#010x}, not the magic number {MAGIC:#010x}"
            )))
        }
    };
    let options = naga::front::spv::Options {
        adjust_coordinate_space: false,
        strict_capabilities: true,
        block_ctx_dump_prefix: None,
    };
    let module = naga::front::spv::Frontend::new(words.iter().copied(), &options)
        .parse()
        .map_err(|err| fail(format!("naga cannot read it: {err}")))?;
    let mut validator = Validator::new(ValidationFlags::all(), Capabilities::IMMEDIATES);
    validator.validate(&module).map_err(|err| {
        fail(format!(
            "invalid: {}",
            super::naga_compile::with_sources(err.as_inner())
        ))
    })?;
    super::naga_compile::from_validated_spirv(words, &module, file)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn shipped() -> Compiled {
        let scene = crate::scene::Scene::parse(
            "version = 1\n[object]\ntype = \"sphere\"\nradius = 1.0\n",
            "t.toml",
        )
        .unwrap();
        crate::assembly::compile(&scene).unwrap()
    }

    fn bytes(words: &[u32], to: fn(u32) -> [u8; 4]) -> Vec<u8> {
        words.iter().flat_map(|w| to(*w)).collect()
    }

    #[test]
    fn naga_reads_back_what_it_wrote_with_the_same_interface() {
        let kernel = shipped();
        for order in [u32::to_le_bytes, u32::to_be_bytes] {
            let loaded = load(&bytes(kernel.words(), order), "k.spv").unwrap();
            assert_eq!(loaded.words(), kernel.words());
            assert_eq!(loaded.entry_point, kernel.entry_point);
            assert_eq!(loaded.workgroup_size, kernel.workgroup_size);
            assert_eq!(loaded.immediate_size, kernel.immediate_size);
            let offsets = |c: &Compiled| -> Vec<u32> {
                c.immediate_members.iter().map(|(_, at)| *at).collect()
            };
            assert_eq!(offsets(&loaded), offsets(&kernel));
            let places = |c: &Compiled| -> Vec<_> {
                c.bindings
                    .iter()
                    .map(|b| (b.group, b.binding, b.kind))
                    .collect()
            };
            assert_eq!(places(&loaded), places(&kernel));
            // Without debug info nothing is named: offsets and bindings decide.
            assert!(loaded
                .immediate_members
                .iter()
                .all(|(name, _)| name.is_empty()));
            crate::render::check_interface(&loaded, "k.spv").unwrap();
            let all = crate::film::AovSet::all();
            assert_eq!(crate::render::written_aovs(&loaded, &all), all);
        }
    }

    #[test]
    fn what_is_not_spirv_is_refused_with_the_reason() {
        let err = load(b"not a module", "k.spv").unwrap_err();
        assert_eq!(
            err.to_string(),
            "k.spv: 12 bytes is not a SPIR-V module (a header of 5 words, then whole 4-byte words)"
        );
        let err = load(&[0u8; 20], "k.spv").unwrap_err();
        assert!(
            err.to_string().contains("not the magic number 0x07230203"),
            "{err}"
        );
        let mut cut = bytes(shipped().words(), u32::to_le_bytes);
        cut.truncate(cut.len() / 2 / 4 * 4);
        let err = load(&cut, "k.spv").unwrap_err();
        assert!(
            err.to_string().starts_with("k.spv: naga cannot read it: "),
            "{err}"
        );
    }
}
