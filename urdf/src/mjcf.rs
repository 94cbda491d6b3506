//! Rewriting MuJoCo MJCF files into morphology and gravity variants (the kind gym-extensions
//! builds): scale the `size` of named geoms, set `<option gravity>`.
//!
//! The rewrite is a splice, not a re-serialisation: quick-xml only tells where each element's
//! tag lies in the input, the edited attribute values are cut into a copy of the original text,
//! and every other byte (comments, whitespace, CRLF, tabs, attribute order and quoting) stays as
//! it was. A rewrite with no edits returns the input unchanged.

use std::collections::HashSet;
use std::fmt::Write as _;
use std::ops::Range;

use mpcfolio_core::{Error, Result};
use quick_xml::events::Event;
use quick_xml::Reader;

/// What to change in an MJCF file. The default changes nothing.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct MjcfEdits {
    /// `(geom name, factor)`: every number of that geom's `size` attribute is multiplied by the
    /// factor (finite, > 0). Nothing else of the geom changes (not `fromto`, not `pos`).
    pub geom_size_scales: Vec<(String, f64)>,
    /// The new `<option gravity>` (m/s², world frame).
    pub gravity: Option<[f64; 3]>,
}

impl MjcfEdits {
    /// True when the rewrite would return its input unchanged.
    pub fn is_empty(&self) -> bool {
        self.geom_size_scales.is_empty() && self.gravity.is_none()
    }
}

/// Apply `edits` to the MJCF text `xml`. `source_name` names the file in errors.
///
/// Errors (naming the file, the element and attribute, and what is wrong): malformed XML or a
/// root that is not `<mujoco>`; a geom that is missing, named more than once, listed twice in
/// the edits, or has no `size`; a `size` that is not all numbers; a factor that is not finite
/// and > 0; a gravity component that is not finite.
pub fn rewrite_mjcf(source_name: &str, xml: &str, edits: &MjcfEdits) -> Result<String> {
    check_edits(source_name, edits)?;
    let outline = Outline::read(source_name, xml)?;
    let mut splices: Vec<(Range<usize>, String)> = Vec::new();

    for (name, factor) in &edits.geom_size_scales {
        let field = format!("geom {name:?} size");
        let geom = outline.geom(source_name, name)?;
        let Some(size) = geom.tag.attr(xml, "size") else {
            return Err(Error::invalid(
                source_name,
                field,
                "the geom has no size attribute (a size inherited from a default class is \
                 not scaled)",
            ));
        };
        let scaled = scale_numbers(&xml[size.clone()], *factor)
            .map_err(|message| Error::invalid(source_name, &field, message))?;
        splices.push((size.clone(), scaled));
    }

    if let Some(gravity) = edits.gravity {
        let value = format!("{} {} {}", gravity[0], gravity[1], gravity[2]);
        if outline.options.is_empty() {
            if outline.root_is_empty {
                return Err(Error::invalid(
                    source_name,
                    "option gravity",
                    "the root is an empty <mujoco/> tag; there is nowhere to add <option>",
                ));
            }
            let at = outline.root.span.end;
            splices.push((at..at, format!("<option gravity=\"{value}\"/>")));
        }
        // Every top-level <option> gets it: should a file repeat <option>, no copy can then
        // override the new gravity, whichever MuJoCo reads last.
        for option in &outline.options {
            match option.attr(xml, "gravity") {
                Some(span) => splices.push((span.clone(), value.clone())),
                None => {
                    let at = option.name_end;
                    splices.push((at..at, format!(" gravity=\"{value}\"")));
                }
            }
        }
    }

    Ok(splice(xml, splices))
}

/// The names of all named `<geom>` elements of an MJCF file, in document order (duplicates
/// included). `source_name` names the file in errors.
pub fn geom_names(source_name: &str, xml: &str) -> Result<Vec<String>> {
    let outline = Outline::read(source_name, xml)?;
    Ok(outline.geoms.into_iter().filter_map(|g| g.name).collect())
}

fn check_edits(source_name: &str, edits: &MjcfEdits) -> Result<()> {
    let mut seen = HashSet::new();
    for (name, factor) in &edits.geom_size_scales {
        let field = format!("geom {name:?} size");
        if !seen.insert(name.as_str()) {
            return Err(Error::invalid(
                source_name,
                field,
                "the geom is listed twice in the size scales",
            ));
        }
        if !(factor.is_finite() && *factor > 0.0) {
            return Err(Error::invalid(
                source_name,
                field,
                format!("scale factor {factor} must be finite and > 0"),
            ));
        }
    }
    if let Some(gravity) = edits.gravity {
        if let Some(bad) = gravity.iter().find(|g| !g.is_finite()) {
            return Err(Error::invalid(
                source_name,
                "option gravity",
                format!(
                    "component {bad} of {} {} {} must be finite",
                    gravity[0], gravity[1], gravity[2]
                ),
            ));
        }
    }
    Ok(())
}

/// Multiply each whitespace-separated number of `value` by `factor`, keeping the whitespace
/// between them. A number the factor leaves unchanged keeps its original spelling.
fn scale_numbers(value: &str, factor: f64) -> std::result::Result<String, String> {
    let mut out = String::with_capacity(value.len() + 8);
    let mut copied = 0;
    let mut count = 0;
    for token in value.split_ascii_whitespace() {
        // `token` is a subslice of `value`; its offset is the pointer difference.
        let start = token.as_ptr() as usize - value.as_ptr() as usize;
        out.push_str(&value[copied..start]);
        let x: f64 = match token.parse() {
            Ok(x) if f64::is_finite(x) => x,
            _ => {
                return Err(format!(
                    "{token:?} is not a finite number (size is {value:?})"
                ))
            }
        };
        let y = x * factor;
        if !y.is_finite() {
            return Err(format!("{token:?} times {factor} overflows"));
        }
        if y == x {
            out.push_str(token);
        } else {
            write!(out, "{y}").expect("writing to a String cannot fail");
        }
        copied = start + token.len();
        count += 1;
    }
    if count == 0 {
        return Err(format!("size {value:?} has no numbers"));
    }
    out.push_str(&value[copied..]);
    Ok(out)
}

/// Replace each byte range of `xml` by its text. Ranges must not overlap; empty ones insert.
fn splice(xml: &str, mut splices: Vec<(Range<usize>, String)>) -> String {
    splices.sort_by_key(|(range, _)| (range.start, range.end));
    let extra: usize = splices.iter().map(|(_, text)| text.len()).sum();
    let mut out = String::with_capacity(xml.len() + extra);
    let mut copied = 0;
    for (range, text) in splices {
        debug_assert!(copied <= range.start, "overlapping splices");
        out.push_str(&xml[copied..range.start]);
        out.push_str(&text);
        copied = range.end;
    }
    out.push_str(&xml[copied..]);
    out
}

/// Where the elements the rewrite may touch lie in the input.
struct Outline {
    /// The `<mujoco ...>` start tag.
    root: Tag,
    root_is_empty: bool,
    geoms: Vec<Geom>,
    /// `<option>` elements that are children of the root.
    options: Vec<Tag>,
}

struct Geom {
    name: Option<String>,
    tag: Tag,
}

/// One start or empty tag: its byte span in the input, where its name ends (the place to insert
/// a new attribute) and its attributes.
struct Tag {
    span: Range<usize>,
    name_end: usize,
    attrs: Vec<Attr>,
}

struct Attr {
    name: Range<usize>,
    /// The value between the quotes, still escaped.
    value: Range<usize>,
}

impl Tag {
    fn attr(&self, xml: &str, name: &str) -> Option<&Range<usize>> {
        self.attrs
            .iter()
            .find(|a| &xml[a.name.clone()] == name)
            .map(|a| &a.value)
    }
}

/// The length of a leading UTF-8 byte-order mark: quick-xml skips it and counts its positions
/// from after it, while the splices here index the whole text.
pub(crate) fn bom_len(xml: &str) -> usize {
    if xml.starts_with('\u{feff}') {
        '\u{feff}'.len_utf8()
    } else {
        0
    }
}

impl Outline {
    fn read(source_name: &str, xml: &str) -> Result<Self> {
        let mut reader = Reader::from_str(xml);
        let bom = bom_len(xml);
        // The elements open at this point, with where their start tag begins.
        let mut open: Vec<(String, usize)> = Vec::new();
        let mut root: Option<(Tag, bool)> = None;
        let mut geoms = Vec::new();
        let mut options = Vec::new();
        loop {
            let event = reader.read_event().map_err(|e| {
                let at = reader.error_position() as usize + bom;
                Error::invalid(source_name, "xml", format!("{}: {e}", position(xml, at)))
            })?;
            let end = reader.buffer_position() as usize + bom;
            let (start, is_empty) = match &event {
                Event::Start(tag) => (end - tag.len() - "<>".len(), false),
                Event::Empty(tag) => (end - tag.len() - "</>".len(), true),
                Event::End(_) => {
                    open.pop();
                    continue;
                }
                // quick-xml accepts text around the root; MuJoCo's parser does not.
                Event::GeneralRef(text) if open.is_empty() => {
                    let at = end - text.len() - "&;".len();
                    return Err(Error::invalid(
                        source_name,
                        "xml",
                        format!("{}: text outside the root element", position(xml, at)),
                    ));
                }
                Event::Text(text) if open.is_empty() => {
                    let text = String::from_utf8_lossy(text);
                    if !text.trim_start_matches('\u{feff}').trim().is_empty() {
                        let at = end - text.len();
                        return Err(Error::invalid(
                            source_name,
                            "xml",
                            format!("{}: text outside the root element", position(xml, at)),
                        ));
                    }
                    continue;
                }
                Event::Eof => break,
                _ => continue,
            };
            let (Event::Start(tag) | Event::Empty(tag)) = &event else {
                unreachable!("only tags reach here")
            };
            debug_assert_eq!(xml.as_bytes()[start], b'<');
            let element = String::from_utf8_lossy(tag.name().as_ref()).into_owned();
            let span = start..end;

            if open.is_empty() {
                if root.is_some() {
                    return Err(Error::invalid(
                        source_name,
                        "xml",
                        format!(
                            "{}: a second root element <{element}>",
                            position(xml, start)
                        ),
                    ));
                }
                if element != "mujoco" {
                    return Err(Error::invalid(
                        source_name,
                        "xml",
                        format!(
                            "{}: the root element is <{element}>, not <mujoco>",
                            position(xml, start)
                        ),
                    ));
                }
                root = Some((scan_tag(source_name, xml, span, is_empty)?, is_empty));
            } else if element == "geom" {
                let tag = scan_tag(source_name, xml, span, is_empty)?;
                let name = tag
                    .attr(xml, "name")
                    .map(|value| unescape(source_name, xml, value))
                    .transpose()?;
                geoms.push(Geom { name, tag });
            } else if element == "option" && open.len() == 1 {
                options.push(scan_tag(source_name, xml, span, is_empty)?);
            }
            if !is_empty {
                open.push((element, start));
            }
        }
        // quick-xml checks that end tags match but not that every tag is closed by the end.
        if let Some((element, start)) = open.last() {
            return Err(Error::invalid(
                source_name,
                "xml",
                format!("{}: <{element}> is never closed", position(xml, *start)),
            ));
        }
        let Some((root, root_is_empty)) = root else {
            return Err(Error::invalid(
                source_name,
                "xml",
                "no <mujoco> root element",
            ));
        };
        Ok(Outline {
            root,
            root_is_empty,
            geoms,
            options,
        })
    }

    /// The one geom named `name`, or an error that lists the names there are.
    fn geom(&self, source_name: &str, name: &str) -> Result<&Geom> {
        let mut found = self
            .geoms
            .iter()
            .filter(|g| g.name.as_deref() == Some(name));
        let Some(first) = found.next() else {
            return Err(Error::invalid(
                source_name,
                format!("geom {name:?}"),
                format!("no geom named {name:?}; {}", self.known_names()),
            ));
        };
        let others = found.count();
        if others > 0 {
            return Err(Error::invalid(
                source_name,
                format!("geom {name:?}"),
                format!("geom name {name:?} appears {} times", others + 1),
            ));
        }
        Ok(first)
    }

    fn known_names(&self) -> String {
        const SHOWN: usize = 12;
        let names: Vec<&str> = self
            .geoms
            .iter()
            .filter_map(|g| g.name.as_deref())
            .collect();
        if names.is_empty() {
            return "the file has no named geoms".into();
        }
        let mut text = format!("known: {}", names[..names.len().min(SHOWN)].join(", "));
        if names.len() > SHOWN {
            write!(text, ", ... ({} more)", names.len() - SHOWN).expect("String write");
        }
        text
    }
}

/// Find the attributes inside the tag at `span` (`<name a="1" b='2'>` or `.../>`), by hand:
/// quick-xml hands out attribute values, not where they are.
fn scan_tag(source_name: &str, xml: &str, span: Range<usize>, is_empty: bool) -> Result<Tag> {
    let bytes = xml.as_bytes();
    let inner_end = span.end - if is_empty { 2 } else { 1 };
    let is_space = |b: u8| matches!(b, b' ' | b'\t' | b'\n' | b'\r');
    let mut i = span.start + 1;
    while i < inner_end && !is_space(bytes[i]) {
        i += 1;
    }
    let name_end = i;
    let element = &xml[span.start + 1..name_end];
    let fail = |at: usize, what: &str| {
        Error::invalid(
            source_name,
            format!("<{element}>"),
            format!("{}: {what}", position(xml, at)),
        )
    };

    let mut attrs: Vec<Attr> = Vec::new();
    loop {
        while i < inner_end && is_space(bytes[i]) {
            i += 1;
        }
        if i >= inner_end {
            break;
        }
        let name_start = i;
        while i < inner_end && !is_space(bytes[i]) && bytes[i] != b'=' {
            i += 1;
        }
        let name = name_start..i;
        if name.is_empty() {
            return Err(fail(name_start, "an attribute without a name"));
        }
        while i < inner_end && is_space(bytes[i]) {
            i += 1;
        }
        if i >= inner_end || bytes[i] != b'=' {
            return Err(fail(name_start, "an attribute without `=value`"));
        }
        i += 1;
        while i < inner_end && is_space(bytes[i]) {
            i += 1;
        }
        let quote = match bytes.get(i) {
            Some(&q @ (b'"' | b'\'')) if i < inner_end => q,
            _ => return Err(fail(name_start, "an attribute value without quotes")),
        };
        let value_start = i + 1;
        let Some(len) = bytes[value_start..inner_end]
            .iter()
            .position(|&b| b == quote)
        else {
            return Err(fail(
                name_start,
                "an attribute value without its closing quote",
            ));
        };
        let value = value_start..value_start + len;
        i = value.end + 1;
        if attrs
            .iter()
            .any(|a| xml[a.name.clone()] == xml[name.clone()])
        {
            let what = format!("attribute {} appears twice", &xml[name.clone()]);
            return Err(fail(name_start, &what));
        }
        attrs.push(Attr { name, value });
    }
    Ok(Tag {
        span,
        name_end,
        attrs,
    })
}

fn unescape(source_name: &str, xml: &str, value: &Range<usize>) -> Result<String> {
    quick_xml::escape::unescape(&xml[value.clone()])
        .map(|name| name.into_owned())
        .map_err(|e| {
            Error::invalid(
                source_name,
                "geom name",
                format!("{}: {e}", position(xml, value.start)),
            )
        })
}

/// "line L, column C (byte B)" (1-based line and column, column and byte counted in bytes) of a
/// byte offset, for error messages.
pub(crate) fn position(xml: &str, at: usize) -> String {
    let before = &xml.as_bytes()[..at.min(xml.len())];
    let line = before.iter().filter(|&&b| b == b'\n').count() + 1;
    let column = before.len()
        - before
            .iter()
            .rposition(|&b| b == b'\n')
            .map_or(0, |p| p + 1)
        + 1;
    format!("line {line}, column {column} (byte {at})")
}

#[cfg(test)]
mod tests;
