//! The generated bindings — `include/trolley/messages.h` (C/C++) and `python/trolley/_messages.py`
//! (ctypes) — are generated from the Rust message definitions: struct layouts from
//! `trolley_msgs::layout` (offsets measured by the compiler), documentation and constants from
//! the source (`shared/msgs/src`). This test writes what the definitions give under
//! `target/generated/` and fails when a committed file differs from it; `bash .ci/generated-check
//! --write` (the one explicit command that rewrites generated files) copies them over. A test
//! never rewrites a committed file.
//! It also checks that `trolley.h` declares exactly the functions the library exports.

use std::collections::BTreeMap;
use std::fmt::Write;
use std::path::{Path, PathBuf};
use syn::{Attribute, Expr, Fields, Item, Lit, Type};
use trolley_msgs::layout::{ALL, Layout};

fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

/// What the message sources say beyond the layouts.
#[derive(Default)]
struct Source {
    /// Struct name → (its doc, field name → doc).
    docs: BTreeMap<String, (String, BTreeMap<String, String>)>,
    /// (group, [(name, Rust type, value expression, doc)]) in source order; group "" = top level.
    consts: Vec<(String, String, Vec<Const>)>,
    /// Enums: (name, doc, [(variant, value, doc)]).
    enums: Vec<(String, String, Vec<Variant>)>,
}

/// An enum variant: name, value, doc.
type Variant = (String, i64, String);

struct Const {
    name: String,
    ty: String,
    value: String,
    doc: String,
}

fn doc_of(attrs: &[Attribute]) -> String {
    let mut lines = Vec::new();
    for a in attrs {
        if !a.path().is_ident("doc") {
            continue;
        }
        if let syn::Meta::NameValue(nv) = &a.meta
            && let Expr::Lit(l) = &nv.value
            && let Lit::Str(s) = &l.lit
        {
            lines.push(s.value().trim().to_string());
        }
    }
    // Rustdoc links read as code in C and Python: [`X`] → `X`.
    lines.join(" ").replace("[`", "`").replace("`]", "`")
}

fn tokens(e: &impl quote::ToTokens) -> String {
    e.to_token_stream().to_string()
}

fn consts_of(items: &[Item]) -> Vec<Const> {
    items
        .iter()
        .filter_map(|i| match i {
            Item::Const(c) if matches!(c.vis, syn::Visibility::Public(_)) => Some(Const {
                name: c.ident.to_string(),
                ty: tokens(&*c.ty),
                value: tokens(&*c.expr),
                doc: doc_of(&c.attrs),
            }),
            _ => None,
        })
        .collect()
}

fn read_source() -> Source {
    let dir = repo().join("shared/msgs/src");
    let mut files: Vec<PathBuf> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| {
            let n = p.file_name().unwrap().to_str().unwrap();
            n.ends_with(".rs") && !["lib.rs", "layout.rs"].contains(&n)
        })
        .collect();
    files.sort();
    let mut src = Source::default();
    for f in files {
        let file = syn::parse_file(&std::fs::read_to_string(&f).unwrap()).unwrap();
        let top = consts_of(&file.items);
        if !top.is_empty() {
            src.consts.push((String::new(), String::new(), top));
        }
        for item in &file.items {
            match item {
                Item::Mod(m) if matches!(m.vis, syn::Visibility::Public(_)) => {
                    if let Some((_, items)) = &m.content {
                        src.consts
                            .push((m.ident.to_string(), doc_of(&m.attrs), consts_of(items)));
                    }
                }
                Item::Struct(s) => {
                    let mut fields = BTreeMap::new();
                    if let Fields::Named(n) = &s.fields {
                        for f in &n.named {
                            fields.insert(f.ident.as_ref().unwrap().to_string(), doc_of(&f.attrs));
                        }
                    }
                    src.docs
                        .insert(s.ident.to_string(), (doc_of(&s.attrs), fields));
                }
                Item::Enum(e) if e.attrs.iter().any(|a| a.path().is_ident("repr")) => {
                    let mut next = 0i64;
                    let variants = e
                        .variants
                        .iter()
                        .map(|v| {
                            if let Some((_, Expr::Lit(l))) = &v.discriminant
                                && let Lit::Int(i) = &l.lit
                            {
                                next = i.base10_parse().unwrap();
                            }
                            let out = (v.ident.to_string(), next, doc_of(&v.attrs));
                            next += 1;
                            out
                        })
                        .collect();
                    src.enums
                        .push((e.ident.to_string(), doc_of(&e.attrs), variants));
                }
                _ => {}
            }
        }
    }
    src
}

/// `PoseMode` → `POSE_MODE`, `Fix2D` → `FIX_2D`, `pose_flags` → `POSE_FLAGS`.
fn screaming(s: &str) -> String {
    let mut out = String::new();
    let mut prev: Option<char> = None;
    for c in s.chars() {
        if let Some(p) = prev
            && ((c.is_ascii_uppercase() && p.is_ascii_lowercase())
                || (c.is_ascii_digit() && p.is_ascii_alphabetic()))
        {
            out.push('_');
        }
        out.push(c.to_ascii_uppercase());
        prev = Some(c);
    }
    out
}

/// A Rust primitive's C and ctypes names.
fn primitive(rust: &str) -> Option<(&'static str, &'static str)> {
    const TABLE: [(&str, &str, &str); 9] = [
        ("f64", "double", "ctypes.c_double"),
        ("f32", "float", "ctypes.c_float"),
        ("u64", "uint64_t", "ctypes.c_uint64"),
        ("u32", "uint32_t", "ctypes.c_uint32"),
        ("u16", "uint16_t", "ctypes.c_uint16"),
        ("u8", "uint8_t", "ctypes.c_uint8"),
        ("i8", "int8_t", "ctypes.c_int8"),
        ("i32", "int32_t", "ctypes.c_int32"),
        ("i64", "int64_t", "ctypes.c_int64"),
    ];
    TABLE
        .iter()
        .find(|(r, _, _)| *r == rust)
        .map(|(_, c, py)| (*c, *py))
}

/// A field's C declaration from its Rust type: `double name[6][6]`.
fn c_decl(ty: &str, name: &str) -> String {
    fn walk(t: &Type, dims: &mut Vec<String>) -> String {
        match t {
            Type::Array(a) => {
                let len = match &a.len {
                    Expr::Lit(l) => tokens(l),
                    Expr::Path(p) => {
                        format!("TROLLEY_{}", p.path.segments.last().unwrap().ident)
                    }
                    other => panic!("array length {}", tokens(other)),
                };
                dims.push(len);
                walk(&a.elem, dims)
            }
            Type::Path(p) => {
                let id = p.path.segments.last().unwrap().ident.to_string();
                primitive(&id).map_or(format!("trolley_{id}"), |(c, _)| c.to_string())
            }
            other => panic!("field type {}", tokens(other)),
        }
    }
    let t: Type = syn::parse_str(ty).unwrap();
    let mut dims = Vec::new();
    let base = walk(&t, &mut dims);
    let dims: String = dims.iter().map(|d| format!("[{d}]")).collect();
    format!("{base} {name}{dims}")
}

fn c_const_type(ty: &str) -> &'static str {
    match ty {
        "u8" => "uint8_t",
        "u16" => "uint16_t",
        "u32" => "uint32_t",
        "u64" => "uint64_t",
        "usize" => "size_t",
        other => panic!("constant type {other}"),
    }
}

fn comment(out: &mut String, indent: &str, doc: &str) {
    if !doc.is_empty() {
        writeln!(out, "{indent}/** {} */", doc.replace("*/", "* /")).unwrap();
    }
}

fn header(src: &Source) -> String {
    let mut h = String::new();
    h.push_str(
        "/* trolley message structs, mirrored from the Rust definitions (shared/msgs).\n \
         * GENERATED by shared/client-c/tests/headers.rs: do not edit; regenerate with\n \
         * bash .ci/generated-check --write.\n \
         * Units SI, world frame ENU, body frame FLU (REP-103); quaternions [x, y, z, w]. */\n\
         #ifndef TROLLEY_MESSAGES_H\n#define TROLLEY_MESSAGES_H\n\n\
         #include <stddef.h>\n#include <stdint.h>\n\n\
         #ifdef __cplusplus\n#define TROLLEY_STATIC_ASSERT static_assert\n\
         #else\n#define TROLLEY_STATIC_ASSERT _Static_assert\n#endif\n\n",
    );
    for (group, doc, consts) in &src.consts {
        if !group.is_empty() {
            comment(&mut h, "", &format!("`{group}`: {doc}"));
        }
        for c in consts {
            comment(&mut h, "", &c.doc);
            let name = if group.is_empty() {
                format!("TROLLEY_{}", c.name)
            } else {
                format!("TROLLEY_{}_{}", screaming(group), c.name)
            };
            writeln!(h, "#define {name} (({})({}))", c_const_type(&c.ty), c.value).unwrap();
        }
        h.push('\n');
    }
    for (name, doc, variants) in &src.enums {
        comment(&mut h, "", doc);
        for (v, value, vdoc) in variants {
            comment(&mut h, "", vdoc);
            writeln!(
                h,
                "#define TROLLEY_{}_{} {value}",
                screaming(name),
                screaming(v)
            )
            .unwrap();
        }
        h.push('\n');
    }
    for l in ALL {
        let (doc, field_docs) = &src.docs[l.name];
        comment(&mut h, "", doc);
        if !l.type_name.is_empty() {
            writeln!(
                h,
                "#define TROLLEY_{}_TYPE_NAME \"{}\"",
                screaming(l.name),
                l.type_name
            )
            .unwrap();
        }
        writeln!(h, "typedef struct trolley_{} {{", l.name).unwrap();
        for f in l.fields {
            comment(&mut h, "    ", &field_docs[f.name]);
            writeln!(h, "    {};", c_decl(f.ty, f.name)).unwrap();
        }
        writeln!(h, "}} trolley_{};", l.name).unwrap();
        writeln!(
            h,
            "TROLLEY_STATIC_ASSERT(sizeof(trolley_{0}) == {1}, \"trolley_{0}: size differs from the Rust struct\");",
            l.name, l.size
        )
        .unwrap();
        for f in l.fields {
            writeln!(
                h,
                "TROLLEY_STATIC_ASSERT(offsetof(trolley_{0}, {1}) == {2}, \"trolley_{0}.{1}: offset differs from the Rust struct\");",
                l.name, f.name, f.offset
            )
            .unwrap();
        }
        h.push('\n');
    }
    h.push_str("#endif /* TROLLEY_MESSAGES_H */\n");
    h
}

/// A field's ctypes type from its Rust type: `(ctypes.c_double * 6) * 6`.
fn py_type(ty: &str) -> String {
    fn walk(t: &Type) -> String {
        match t {
            Type::Array(a) => {
                let len = match &a.len {
                    Expr::Lit(l) => tokens(l),
                    Expr::Path(p) => p.path.segments.last().unwrap().ident.to_string(),
                    other => panic!("array length {}", tokens(other)),
                };
                format!("({} * {len})", walk(&a.elem))
            }
            Type::Path(p) => {
                let id = p.path.segments.last().unwrap().ident.to_string();
                primitive(&id).map_or(id, |(_, py)| py.to_string())
            }
            other => panic!("field type {}", tokens(other)),
        }
    }
    let s = walk(&syn::parse_str(ty).unwrap());
    s.strip_prefix('(')
        .and_then(|x| x.strip_suffix(')'))
        .map_or(s.clone(), str::to_string)
}

fn python(src: &Source) -> String {
    let mut p = String::new();
    p.push_str(
        "\"\"\"trolley message structs as ctypes classes, mirrored from the Rust definitions.\n\n\
         GENERATED by shared/client-c/tests/headers.rs: do not edit; regenerate with\n\
         ``bash .ci/generated-check --write``. Units SI, world frame ENU,\n\
         body frame FLU (REP-103); quaternions [x, y, z, w].\n\"\"\"\n\n\
         import ctypes\nimport enum\n\n",
    );
    for (group, doc, consts) in &src.consts {
        if group.is_empty() {
            for c in consts {
                writeln!(p, "{} = {}\n\"\"\"{}\"\"\"\n", c.name, c.value, c.doc).unwrap();
            }
            continue;
        }
        writeln!(p, "\nclass {group}:\n    \"\"\"{doc}\"\"\"\n").unwrap();
        for c in consts {
            writeln!(
                p,
                "    {} = {}\n    \"\"\"{}\"\"\"\n",
                c.name, c.value, c.doc
            )
            .unwrap();
        }
    }
    for (name, doc, variants) in &src.enums {
        writeln!(p, "\nclass {name}(enum.IntEnum):\n    \"\"\"{doc}\"\"\"\n").unwrap();
        for (v, value, vdoc) in variants {
            writeln!(
                p,
                "    {} = {value}\n    \"\"\"{vdoc}\"\"\"\n",
                screaming(v)
            )
            .unwrap();
        }
    }
    for l in ALL {
        let (doc, field_docs) = &src.docs[l.name];
        writeln!(
            p,
            "\nclass {}(ctypes.Structure):\n    \"\"\"{doc}\n",
            l.name
        )
        .unwrap();
        for f in l.fields {
            writeln!(p, "    ``{}``: {}", f.name, field_docs[f.name]).unwrap();
        }
        p.push_str("    \"\"\"\n\n");
        if !l.type_name.is_empty() {
            writeln!(p, "    TYPE_NAME = \"{}\"", l.type_name).unwrap();
        }
        p.push_str("    _fields_ = [\n");
        for f in l.fields {
            writeln!(p, "        (\"{}\", {}),", f.name, py_type(f.ty)).unwrap();
        }
        p.push_str("    ]\n\n");
    }
    p.push_str("\n# Sizes and field offsets of the Rust structs: checked against ctypes and the library.\nLAYOUTS = {\n");
    for l in ALL {
        let offsets: Vec<String> = l
            .fields
            .iter()
            .map(|f| format!("\"{}\": {}", f.name, f.offset))
            .collect();
        writeln!(
            p,
            "    \"{}\": ({}, {{{}}}),",
            l.name,
            l.size,
            offsets.join(", ")
        )
        .unwrap();
    }
    p.push_str("}\n");
    p
}

/// Writes `want` under `target/generated/` (what `.ci/generated-check --write` installs) and
/// checks that the committed `path` holds it.
fn check_generated(path: &Path, want: &str) {
    let generated = repo().join("target/generated");
    std::fs::create_dir_all(&generated).unwrap();
    std::fs::write(generated.join(path.file_name().unwrap()), want).unwrap();
    let have = std::fs::read_to_string(path).unwrap_or_default();
    assert!(
        have == want,
        "{} is out of date with the Rust message definitions: run bash .ci/generated-check --write",
        path.display()
    );
}

#[test]
fn messages_header_matches_the_rust_definitions() {
    let src = read_source();
    check_generated(
        &repo().join("shared/client-c/include/trolley/messages.h"),
        &header(&src),
    );
}

#[test]
fn python_mirrors_match_the_rust_definitions() {
    let src = read_source();
    check_generated(&repo().join("python/trolley/_messages.py"), &python(&src));
}

#[test]
fn every_layout_is_described() {
    let src = read_source();
    for l in ALL {
        let (_, docs) = src
            .docs
            .get(l.name)
            .unwrap_or_else(|| panic!("{} has no source", l.name));
        for f in l.fields {
            assert!(
                docs.contains_key(f.name),
                "{}.{} missing in the source",
                l.name,
                f.name
            );
        }
        assert_eq!(
            docs.len(),
            l.fields.len(),
            "{}: the layout table lists every field",
            l.name
        );
    }
    let _: &[Layout] = &ALL;
}

#[test]
fn c_declarations_of_rust_types() {
    assert_eq!(c_decl("[[f64; 6]; 6]", "p"), "double p[6][6]");
    assert_eq!(
        c_decl("[Metric; crate::MAX_METRICS]", "m"),
        "trolley_Metric m[TROLLEY_MAX_METRICS]"
    );
    assert_eq!(py_type("[[f64; 6]; 6]"), "(ctypes.c_double * 6) * 6");
    assert_eq!(screaming("Fix2D"), "FIX_2D");
    assert_eq!(screaming("DeadReckoning"), "DEAD_RECKONING");
}

/// The functions `trolley.h` declares are exactly those the library exports.
#[test]
fn trolley_h_declares_every_exported_function() {
    let mut exported = Vec::new();
    let dir = repo().join("shared/client-c/src");
    for e in std::fs::read_dir(dir).unwrap() {
        let file = syn::parse_file(&std::fs::read_to_string(e.unwrap().path()).unwrap()).unwrap();
        for item in file.items {
            if let Item::Fn(f) = item
                && f.attrs.iter().any(|a| tokens(a).contains("no_mangle"))
            {
                exported.push(f.sig.ident.to_string());
            }
        }
    }
    exported.sort();
    let h =
        std::fs::read_to_string(repo().join("shared/client-c/include/trolley/trolley.h")).unwrap();
    let code = strip_comments(&h);
    let mut declared = Vec::new();
    for (i, _) in code.match_indices("trolley_") {
        if i > 0 && code.as_bytes()[i - 1].is_ascii_alphanumeric() {
            continue;
        }
        let ident: String = code[i..]
            .chars()
            .take_while(|c| c.is_ascii_alphanumeric() || *c == '_')
            .collect();
        if code[i + ident.len()..].starts_with('(') {
            declared.push(ident);
        }
    }
    declared.sort();
    declared.dedup();
    assert_eq!(
        declared, exported,
        "trolley.h and the exported functions differ"
    );
}

fn strip_comments(c: &str) -> String {
    let mut out = String::new();
    let mut rest = c;
    while let Some(start) = rest.find("/*") {
        out.push_str(&rest[..start]);
        rest = rest[start..]
            .find("*/")
            .map_or("", |end| &rest[start + end + 2..]);
    }
    out.push_str(rest);
    out.lines()
        .map(|l| l.split("//").next().unwrap_or(""))
        .collect::<Vec<_>>()
        .join("\n")
}
