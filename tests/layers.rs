//! The layer order lib.rs's doc states, kept by the build: every `crate::`
//! path (and every `super::` path that climbs out of its top-level module)
//! in the library's code outside tests must name a module of a lower layer
//! than its own. The order is read from lib.rs's `# Layers` list, so the doc
//! and the check cannot drift apart; every module lib.rs declares must
//! stand in exactly one layer. And no function outside tests runs past
//! [`MAX_FUNCTION_LINES`].

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

fn repo(path: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join(path)
}

/// lib.rs's `# Layers` list: each module's layer, 1 the lowest. An item is
/// a numbered line and the indented lines under it; its modules are the
/// names in backticks before its first `: `, the rest says what they are.
fn layers(lib: &str) -> BTreeMap<String, usize> {
    let mut items: Vec<(usize, String)> = Vec::new();
    let mut in_section = false;
    for line in lib.lines() {
        let Some(doc) = line.strip_prefix("//!") else {
            continue;
        };
        let text = doc.trim();
        if text.starts_with('#') {
            in_section = text == "# Layers";
            continue;
        }
        if !in_section {
            continue;
        }
        let numbered = text
            .split_once(". ")
            .and_then(|(number, rest)| Some((number.parse::<usize>().ok()?, rest)));
        match numbered {
            Some((layer, rest)) => items.push((layer, rest.to_owned())),
            None if doc.starts_with("    ") && !text.is_empty() => {
                if let Some((_, item)) = items.last_mut() {
                    item.push(' ');
                    item.push_str(text);
                }
            }
            None => {}
        }
    }
    let mut layers = BTreeMap::new();
    for (layer, item) in items {
        let names = item.split(": ").next().unwrap();
        for name in names.split('`').skip(1).step_by(2) {
            let previous = layers.insert(name.to_owned(), layer);
            assert!(previous.is_none(), "lib.rs's # Layers names `{name}` twice");
        }
    }
    layers
}

/// The modules lib.rs declares (`mod x;`, `pub mod x;`), and the names it
/// re-exports at the crate root with the module they come from.
fn declared(lib: &str) -> (Vec<String>, BTreeMap<String, String>) {
    let mut modules = Vec::new();
    let mut reexports = BTreeMap::new();
    for line in lib.lines() {
        let line = line.trim();
        let item = line
            .strip_prefix("pub ")
            .or_else(|| line.strip_prefix("pub(crate) "))
            .unwrap_or(line);
        if let Some(name) = item.strip_prefix("mod ").and_then(|r| r.strip_suffix(';')) {
            modules.push(name.to_owned());
        } else if let Some(path) = item.strip_prefix("use ").and_then(|r| r.strip_suffix(';')) {
            if let Some((module, names)) = path.split_once("::") {
                for name in names.trim_matches(['{', '}']).split(',') {
                    let name = name.trim().rsplit("::").next().unwrap();
                    reexports.insert(name.to_owned(), module.to_owned());
                }
            }
        }
    }
    (modules, reexports)
}

/// `text` with comments, string literals and character literals blanked
/// out (newlines kept, so offsets and lines stay where they were).
fn code_only(text: &str) -> Vec<u8> {
    let bytes = text.as_bytes();
    let mut out = bytes.to_vec();
    let blank = |out: &mut Vec<u8>, from: usize, to: usize| {
        for b in &mut out[from..to.min(bytes.len())] {
            if *b != b'\n' {
                *b = b' ';
            }
        }
    };
    let mut i = 0;
    while i < bytes.len() {
        let rest = &bytes[i..];
        let ident_before = i > 0 && (bytes[i - 1].is_ascii_alphanumeric() || bytes[i - 1] == b'_');
        if rest.starts_with(b"//") {
            let end = rest
                .iter()
                .position(|b| *b == b'\n')
                .map_or(bytes.len(), |n| i + n);
            blank(&mut out, i, end);
            i = end;
        } else if rest.starts_with(b"/*") {
            let mut depth = 0;
            let mut j = i;
            while j < bytes.len() {
                if bytes[j..].starts_with(b"/*") {
                    depth += 1;
                    j += 2;
                } else if bytes[j..].starts_with(b"*/") {
                    depth -= 1;
                    j += 2;
                    if depth == 0 {
                        break;
                    }
                } else {
                    j += 1;
                }
            }
            blank(&mut out, i, j);
            i = j;
        } else if !ident_before
            && (rest.starts_with(b"r#") || rest.starts_with(b"r\"") || rest.starts_with(b"br"))
        {
            // A raw string: r"..", r#".."#, br#".."#.
            let start = if rest[0] == b'b' { i + 2 } else { i + 1 };
            let hashes = bytes[start..].iter().take_while(|b| **b == b'#').count();
            if bytes.get(start + hashes) != Some(&b'"') {
                i += 1;
                continue;
            }
            let mut close = vec![b'"'];
            close.extend(std::iter::repeat_n(b'#', hashes));
            let body = start + hashes + 1;
            let end = bytes[body..]
                .windows(close.len())
                .position(|w| w == close.as_slice())
                .map_or(bytes.len(), |n| body + n + close.len());
            blank(&mut out, i, end);
            i = end;
        } else if rest[0] == b'"' {
            let mut j = i + 1;
            while j < bytes.len() && bytes[j] != b'"' {
                j += if bytes[j] == b'\\' { 2 } else { 1 };
            }
            blank(&mut out, i, j + 1);
            i = j + 1;
        } else if rest[0] == b'\'' {
            // A character literal ('a', '\n', '\u{..}'), or else a lifetime.
            let end = if rest.get(1) == Some(&b'\\') {
                rest.iter()
                    .skip(2)
                    .position(|b| *b == b'\'')
                    .map(|n| i + n + 3)
            } else {
                let width = text[i + 1..].chars().next().map_or(1, char::len_utf8);
                (rest.get(1 + width) == Some(&b'\'')).then_some(i + width + 2)
            };
            match end {
                Some(end) => {
                    blank(&mut out, i, end);
                    i = end;
                }
                None => i += 1,
            }
        } else {
            i += 1;
        }
    }
    out
}

/// The offset just past the `}` that closes the `{` at `open`.
fn closing(code: &[u8], open: usize) -> usize {
    let mut depth = 0;
    for (j, b) in code.iter().enumerate().skip(open) {
        match b {
            b'{' => depth += 1,
            b'}' => {
                depth -= 1;
                if depth == 0 {
                    return j + 1;
                }
            }
            _ => {}
        }
    }
    code.len()
}

fn is_ident(b: u8) -> bool {
    b.is_ascii_alphanumeric() || b == b'_'
}

fn skip_space(code: &[u8], mut i: usize) -> usize {
    while i < code.len() && code[i].is_ascii_whitespace() {
        i += 1;
    }
    i
}

fn ident_at(code: &[u8], i: usize) -> &str {
    let end = code[i..]
        .iter()
        .position(|b| !is_ident(*b))
        .map_or(code.len(), |n| i + n);
    std::str::from_utf8(&code[i..end]).unwrap()
}

/// Whether the word `word` starts at `i` (not inside a longer identifier).
fn word_at(code: &[u8], i: usize, word: &str) -> bool {
    code[i..].starts_with(word.as_bytes())
        && (i == 0 || !is_ident(code[i - 1]))
        && code.get(i + word.len()).is_none_or(|b| !is_ident(*b))
}

/// The ranges of items under `#[cfg(test)]` (a test module, a test-only
/// function or import): the item runs to its `;` or its block's `}`.
fn test_items(code: &[u8]) -> Vec<(usize, usize)> {
    let text = std::str::from_utf8(code).unwrap();
    let mut ranges = Vec::new();
    for (start, _) in text.match_indices("#[cfg(test)]") {
        let mut i = start + "#[cfg(test)]".len();
        let end = loop {
            match code.get(i) {
                None => break code.len(),
                Some(b';') => break i + 1,
                Some(b'{') => break closing(code, i),
                Some(_) => i += 1,
            }
        };
        ranges.push((start, end));
    }
    ranges
}

/// The inline modules (`mod name { .. }`) of a file, as (start, end, name).
fn inline_modules(code: &[u8]) -> Vec<(usize, usize, String)> {
    let mut modules = Vec::new();
    for i in 0..code.len() {
        if !word_at(code, i, "mod") {
            continue;
        }
        let name_at = skip_space(code, i + 3);
        let name = ident_at(code, name_at);
        let after = skip_space(code, name_at + name.len());
        if !name.is_empty() && code.get(after) == Some(&b'{') {
            modules.push((after, closing(code, after), name.to_owned()));
        }
    }
    modules
}

/// The first segment of each path a `{ .. }` group at `open` imports.
fn group_heads(code: &[u8], open: usize) -> Vec<String> {
    let close = closing(code, open) - 1;
    let inner = std::str::from_utf8(&code[open + 1..close]).unwrap();
    let mut heads = Vec::new();
    let mut depth = 0;
    let mut item_start = true;
    for (k, c) in inner.char_indices() {
        match c {
            '{' => depth += 1,
            '}' => depth -= 1,
            ',' if depth == 0 => item_start = true,
            c if item_start && depth == 0 && !c.is_whitespace() => {
                item_start = false;
                let head = ident_at(inner.as_bytes(), k);
                if !head.is_empty() {
                    heads.push(head.to_owned());
                }
            }
            _ => {}
        }
    }
    heads
}

/// An import of one top-level module by another.
#[derive(Debug, PartialEq)]
struct Import {
    line: usize,
    /// The top-level module (or crate-root name) the path names first.
    target: String,
    /// The path as written, up to its first segment or group.
    path: String,
}

/// Every path in `text` (the file of module `module`, as its segments)
/// that reaches the crate root: `crate::x..`, `crate::{x, y}`, and
/// `super::` chains that climb past the top-level module. Test-only code is
/// left out.
fn root_paths(text: &str, module: &[String]) -> Vec<Import> {
    let code = code_only(text);
    let tests = test_items(&code);
    let inline = inline_modules(&code);
    let line_of = |at: usize| code[..at].iter().filter(|b| **b == b'\n').count() + 1;
    let mut imports = Vec::new();
    let mut i = 0;
    while i < code.len() {
        let starts_path = |word: &str| {
            word_at(&code, i, word)
                && code[i + word.len()..].starts_with(b"::")
                && !(i >= 2 && &code[i - 2..i] == b"::")
        };
        let (climbs, after) = if starts_path("crate") {
            (None, i + "crate::".len())
        } else if starts_path("super") {
            let mut depth = 0;
            let mut j = i;
            while word_at(&code, j, "super") && code[j + 5..].starts_with(b"::") {
                depth += 1;
                j = skip_space(&code, j + "super::".len());
            }
            (Some(depth), j)
        } else {
            i += 1;
            continue;
        };
        let at = i;
        i = after.max(i + 1);
        if tests.iter().any(|(s, e)| (*s..*e).contains(&at)) {
            continue;
        }
        if let Some(depth) = climbs {
            let enclosing = inline
                .iter()
                .filter(|(s, e, _)| (*s..*e).contains(&at))
                .count();
            if depth < module.len() + enclosing {
                continue;
            }
        }
        let after = skip_space(&code, after);
        let heads = if code.get(after) == Some(&b'{') {
            group_heads(&code, after)
        } else {
            vec![ident_at(&code, after).to_owned()]
        };
        let end = if code.get(after) == Some(&b'{') {
            closing(&code, after)
        } else {
            after + heads[0].len()
        };
        let path: String = String::from_utf8_lossy(&code[at..end])
            .split_whitespace()
            .collect::<Vec<_>>()
            .join(" ");
        for target in heads {
            if !target.is_empty() && target != "self" {
                imports.push(Import {
                    line: line_of(at),
                    target,
                    path: path.clone(),
                });
            }
        }
    }
    imports
}

/// The library's source files with their module paths; the binary's (main.rs,
/// cli.rs, cli/) and lib.rs itself are not layered.
fn library_files() -> Vec<(PathBuf, Vec<String>)> {
    fn walk(dir: &Path, files: &mut Vec<PathBuf>) {
        for entry in std::fs::read_dir(dir).unwrap() {
            let path = entry.unwrap().path();
            if path.is_dir() {
                walk(&path, files);
            } else if path.extension().is_some_and(|e| e == "rs") {
                files.push(path);
            }
        }
    }
    let src = repo("src");
    let mut files = Vec::new();
    walk(&src, &mut files);
    files.sort();
    files
        .into_iter()
        .filter_map(|path| {
            let relative = path.strip_prefix(&src).unwrap().with_extension("");
            let mut module: Vec<String> = relative
                .components()
                .map(|c| c.as_os_str().to_string_lossy().into_owned())
                .collect();
            if module.last().is_some_and(|m| m == "mod") {
                module.pop();
            }
            match module[0].as_str() {
                "lib" | "main" | "cli" => None,
                _ => Some((path, module)),
            }
        })
        .collect()
}

/// Every import that breaks the layer order, as messages naming file, line
/// and path.
fn violations() -> Vec<String> {
    let lib = std::fs::read_to_string(repo("src/lib.rs")).unwrap();
    let layers = layers(&lib);
    let (modules, reexports) = declared(&lib);
    let mut problems = Vec::new();
    for module in &modules {
        if !layers.contains_key(module) {
            problems.push(format!(
                "src/lib.rs: module `{module}` stands in no layer of lib.rs's # Layers list"
            ));
        }
    }
    for name in layers.keys() {
        if !modules.contains(name) {
            problems.push(format!(
                "src/lib.rs: # Layers names `{name}`, which lib.rs does not declare"
            ));
        }
    }
    for (path, module) in library_files() {
        let text = std::fs::read_to_string(&path).unwrap();
        let own = &module[0];
        let Some(own_layer) = layers.get(own) else {
            continue;
        };
        for import in root_paths(&text, &module) {
            let target = reexports.get(&import.target).unwrap_or(&import.target);
            if target == own {
                continue;
            }
            let Some(layer) = layers.get(target) else {
                problems.push(format!(
                    "{}:{}: `{}` names `{target}`, which is in no layer",
                    path.strip_prefix(repo("")).unwrap().display(),
                    import.line,
                    import.path
                ));
                continue;
            };
            if layer >= own_layer {
                problems.push(format!(
                    "{}:{}: `{own}` (layer {own_layer}) imports `{}` from `{target}` (layer {layer}); \
                     a module may import only from layers below its own (lib.rs, # Layers)",
                    path.strip_prefix(repo("")).unwrap().display(),
                    import.line,
                    import.path,
                ));
            }
        }
    }
    problems
}

#[test]
fn modules_import_only_from_lower_layers() {
    let problems = violations();
    assert!(problems.is_empty(), "{}", problems.join("\n"));
}

#[test]
fn the_layer_list_covers_the_library() {
    let lib = std::fs::read_to_string(repo("src/lib.rs")).unwrap();
    let layers = layers(&lib);
    // 27 modules in 13 layers at the time of writing; the list must not
    // parse to nothing.
    assert!(layers.len() >= 20, "{layers:?}");
    assert_eq!(layers.get("input"), Some(&1));
    assert!(layers["scene"] > layers["sdf"]);
    assert!(layers["plan"] > layers["job"]);
}

fn module(path: &str) -> Vec<String> {
    path.split("::").map(str::to_owned).collect()
}

fn targets(text: &str, path: &str) -> Vec<(usize, String)> {
    root_paths(text, &module(path))
        .into_iter()
        .map(|i| (i.line, i.target))
        .collect()
}

#[test]
fn the_scan_finds_groups_nested_paths_and_climbing_supers() {
    let text = "use crate::{film::Frame, scene::{self, Scene},\n    vk};\n\
                fn f() { let x = crate::output::encode(); }\n\
                use super::sibling;\n\
                use super::super::shader::Segment;\n\
                mod inner {\n    use super::super::super::hash;\n}\n";
    assert_eq!(
        targets(text, "sdf::compile"),
        [
            (1, "film".to_owned()),
            (1, "scene".to_owned()),
            (1, "vk".to_owned()),
            (3, "output".to_owned()),
            (5, "shader".to_owned()),
            (7, "hash".to_owned()),
        ]
    );
}

#[test]
fn the_scan_skips_tests_comments_and_strings() {
    let text = "// use crate::scene;\n/* crate::plan */\n\
                const S: &str = \"crate::job\";\n\
                const R: &str = r#\"crate::job \"quoted\"\"#;\n\
                fn g<'a>(c: char) -> bool { c == '\"' || c == '\\'' }\n\
                #[cfg(test)]\nmod tests {\n    use crate::scene::Scene;\n}\n\
                #[cfg(test)]\nuse crate::plan;\n\
                use crate::film;\n";
    assert_eq!(targets(text, "output"), [(12, "film".to_owned())]);
}

#[test]
fn the_order_is_read_from_the_doc() {
    let lib =
        "//! # Layers\n//!\n//! 1. [`a`], `b`,\n//!    `c`: the bottom\n//!    of it, `x` not\n\
               //! 2. [`d`]: above\n//!\n//! # Example\n//! 3. `e`: not a layer\n";
    let expected: BTreeMap<String, usize> = [("a", 1), ("b", 1), ("c", 1), ("d", 2)]
        .map(|(m, l)| (m.to_owned(), l))
        .into();
    assert_eq!(layers(lib), expected);
}

/// The longest a function outside tests may be, from its `fn` line to its
/// closing brace.
const MAX_FUNCTION_LINES: usize = 120;

/// Files whose long functions are another change's to split (the
/// renderer's strips), left out until it lands.
const LONG_FUNCTIONS_ELSEWHERE: &[&str] = &["src/render/strips.rs"];

/// Every function in `text` outside tests, as (name, first line, lines).
fn functions(text: &str) -> Vec<(String, usize, usize)> {
    let code = code_only(text);
    let tests = test_items(&code);
    let line_of = |at: usize| code[..at].iter().filter(|b| **b == b'\n').count() + 1;
    let mut found = Vec::new();
    for i in 0..code.len() {
        if !word_at(&code, i, "fn") || tests.iter().any(|(s, e)| (*s..*e).contains(&i)) {
            continue;
        }
        let name_at = skip_space(&code, i + 2);
        let name = ident_at(&code, name_at);
        if name.is_empty() {
            continue; // a function pointer type, `fn(u32) -> u32`
        }
        // The body opens at the first `{` outside the signature's brackets
        // (an array type's `;` or a closure type's parentheses); a `;`
        // there instead ends a declaration without a body.
        let mut depth = 0i32;
        let mut j = name_at + name.len();
        let open = loop {
            match code.get(j) {
                None => break None,
                Some(b'(' | b'[') => depth += 1,
                Some(b')' | b']') => depth -= 1,
                Some(b';') if depth == 0 => break None,
                Some(b'{') if depth == 0 => break Some(j),
                _ => {}
            }
            j += 1;
        };
        if let Some(open) = open {
            let lines = line_of(closing(&code, open) - 1) - line_of(i) + 1;
            found.push((name.to_owned(), line_of(i), lines));
        }
    }
    found
}

#[test]
fn no_function_outside_tests_is_longer_than_the_limit() {
    fn walk(dir: &Path, files: &mut Vec<PathBuf>) {
        for entry in std::fs::read_dir(dir).unwrap() {
            let path = entry.unwrap().path();
            if path.is_dir() {
                walk(&path, files);
            } else if path.extension().is_some_and(|e| e == "rs") {
                files.push(path);
            }
        }
    }
    let mut files = Vec::new();
    walk(&repo("src"), &mut files);
    files.sort();
    let mut long = Vec::new();
    for path in files {
        let relative = path.strip_prefix(repo("")).unwrap().display().to_string();
        if LONG_FUNCTIONS_ELSEWHERE.contains(&relative.as_str()) {
            continue;
        }
        let text = std::fs::read_to_string(&path).unwrap();
        for (name, line, lines) in functions(&text) {
            if lines > MAX_FUNCTION_LINES {
                long.push(format!(
                    "{relative}:{line}: fn {name} is {lines} lines, over {MAX_FUNCTION_LINES}"
                ));
            }
        }
    }
    assert!(long.is_empty(), "{}", long.join("\n"));
}

#[test]
fn functions_are_measured_from_fn_to_their_closing_brace() {
    let text = "fn short(a: [f32; 3], f: fn(u32) -> u32) -> u32 {\n    f(a.len() as u32)\n}\n\
                trait T {\n    fn declared(&self);\n}\n\
                fn braces_in_strings() {\n    let s = \"}}}\";\n    let c = '}';\n}\n\
                #[cfg(test)]\nmod tests {\n    fn long_test() {\n    }\n}\n";
    assert_eq!(
        functions(text),
        [
            ("short".to_owned(), 1, 3),
            ("braces_in_strings".to_owned(), 7, 4)
        ]
    );
}
