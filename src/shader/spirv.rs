//! SPIR-V read back (`render --spirv`): a module the renderer runs as it is,
//! so it is parsed and validated by naga first, to refuse a file that is
//! not SPIR-V or not valid before the driver sees it, and to reflect the
//! interface the renderer checks against what it binds.

use naga::valid::{Capabilities, ValidationFlags, Validator};

use super::{Compiled, ShaderError};

/// The first word of every SPIR-V module (section 2.3 of the specification).
const MAGIC: u32 = 0x0723_0203;

/// `bytes` as SPIR-V words in the host's order, whichever order the file
/// has; `None` if they do not start with the magic number.
pub fn words(bytes: &[u8]) -> Option<Vec<u32>> {
    let little: Vec<u32> = bytes
        .chunks_exact(4)
        .map(|word| u32::from_le_bytes(word.try_into().expect("chunks of 4")))
        .collect();
    match little.first()? {
        &MAGIC => Some(little),
        swapped if swapped.swap_bytes() == MAGIC => {
            Some(little.into_iter().map(u32::swap_bytes).collect())
        }
        _ => None,
    }
}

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
    let Some(words) = words(bytes) else {
        let first = u32::from_le_bytes(bytes[..4].try_into().expect("20 bytes or more"));
        return Err(fail(format!(
            "not SPIR-V: the first word is {first:#010x}, not the magic number {MAGIC:#010x}"
        )));
    };
    let options = naga::front::spv::Options {
        adjust_coordinate_space: false,
        strict_capabilities: true,
        block_ctx_dump_prefix: None,
    };
    let module = naga::front::spv::Frontend::new(words.iter().copied(), &options)
        .parse()
        .map_err(|err| fail(format!("naga cannot read it: {err}")))?;
    let mut validator = Validator::new(
        ValidationFlags::all(),
        Capabilities::IMMEDIATES | Capabilities::TEXTURE_AND_SAMPLER_BINDING_ARRAY,
    );
    validator.validate(&module).map_err(|err| {
        fail(format!(
            "invalid: {}",
            super::naga_compile::with_sources(err.as_inner())
        ))
    })?;
    super::naga_compile::from_validated_spirv(words, &module, file)
}

/// `OpSourceExtension` (section 3.52.2 of the specification): free text a
/// module carries for its tools, with no effect on the code.
const OP_SOURCE_EXTENSION: u32 = 4;

/// The opcodes of the module's sections before its debug instructions
/// (capabilities, extensions, imports, memory model, entry points,
/// execution modes), after which an `OpSourceExtension` goes.
const BEFORE_DEBUG: [u32; 7] = [17, 10, 11, 14, 15, 16, 331];

/// The instructions of `words` after the header, as (opcode, operands).
fn instructions(words: &[u32]) -> impl Iterator<Item = (u32, &[u32])> {
    let mut at = 5.min(words.len());
    std::iter::from_fn(move || {
        let first = *words.get(at)?;
        let count = (first >> 16) as usize;
        let operands = words.get(at + 1..at + count.max(1))?;
        at += count.max(1);
        Some((first & 0xffff, operands))
    })
}

/// A SPIR-V literal string's words: UTF-8, NUL-terminated, padded with NULs.
fn literal_string(text: &str) -> Vec<u32> {
    let mut bytes = text.as_bytes().to_vec();
    bytes.push(0);
    while !bytes.len().is_multiple_of(4) {
        bytes.push(0);
    }
    bytes
        .chunks_exact(4)
        .map(|w| u32::from_le_bytes(w.try_into().expect("chunks of 4")))
        .collect()
}

/// `words` with an `OpSourceExtension` holding `text` first among its
/// debug instructions, where the specification's layout puts it.
pub fn with_source_extension(words: &[u32], text: &str) -> Vec<u32> {
    let mut at = 5.min(words.len());
    for (opcode, operands) in instructions(words) {
        if !BEFORE_DEBUG.contains(&opcode) {
            break;
        }
        at += 1 + operands.len();
    }
    let string = literal_string(text);
    let mut out = words[..at].to_vec();
    out.push(((1 + string.len() as u32) << 16) | OP_SOURCE_EXTENSION);
    out.extend(string);
    out.extend_from_slice(&words[at..]);
    out
}

/// The text of every `OpSourceExtension` of `words`.
pub fn source_extensions(words: &[u32]) -> Vec<String> {
    instructions(words)
        .filter(|(opcode, _)| *opcode == OP_SOURCE_EXTENSION)
        .map(|(_, operands)| {
            let bytes: Vec<u8> = operands.iter().flat_map(|w| w.to_le_bytes()).collect();
            let end = bytes.iter().position(|b| *b == 0).unwrap_or(bytes.len());
            String::from_utf8_lossy(&bytes[..end]).into_owned()
        })
        .collect()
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

    #[test]
    fn a_source_extension_goes_among_the_debug_instructions_and_reads_back() {
        let kernel = shipped();
        assert!(source_extensions(kernel.words()).is_empty());
        let words = with_source_extension(kernel.words(), "vkmarch kernel record: scene t.toml");
        assert_eq!(
            source_extensions(&words),
            ["vkmarch kernel record: scene t.toml"]
        );
        // naga still reads and validates it, and nothing else moved.
        let bytes = bytes(&words, u32::to_le_bytes);
        let loaded = load(&bytes, "k.spv").unwrap();
        assert_eq!(loaded.entry_point, kernel.entry_point);
        assert_eq!(words.len(), kernel.words().len() + 1 + 9);
    }
}
