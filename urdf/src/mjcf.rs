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

impl Outline {
    fn read(source_name: &str, xml: &str) -> Result<Self> {
        let mut reader = Reader::from_str(xml);
        // The elements open at this point, with where their start tag begins.
        let mut open: Vec<(String, usize)> = Vec::new();
        let mut root: Option<(Tag, bool)> = None;
        let mut geoms = Vec::new();
        let mut options = Vec::new();
        loop {
            let event = reader.read_event().map_err(|e| {
                let at = reader.error_position() as usize;
                Error::invalid(source_name, "xml", format!("{}: {e}", position(xml, at)))
            })?;
            let end = reader.buffer_position() as usize;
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
mod tests {
    use super::*;

    // Snippets that mimic gym 0.26.2's MuJoCo files: hopper (empty <option> without gravity,
    // fromto capsules), humanoid (<option> with children), half_cheetah (comment before the
    // root, commented-out elements, "0.046 .145" sizes, gravity), reacher (tabs and CRLF).
    const HOPPER: &str = r#"<mujoco model="hopper">
  <compiler angle="degree" coordinate="global" inertiafromgeom="true"/>
  <default>
    <geom conaffinity="1" condim="1" contype="1" margin="0.001" material="geom" rgba="0.8 0.6 .4 1"/>
  </default>
  <option integrator="RK4" timestep="0.002"/>
  <worldbody>
    <!-- the torso -->
    <geom conaffinity="1" condim="3" name="floor" pos="0 0 0" size="20 20 .125" type="plane"/>
    <body name="torso" pos="0 0 1.25">
      <geom friction="0.9" fromto="0 0 1.45 0 0 1.05" name="torso_geom" size="0.05" type="capsule"/>
      <body name="thigh" pos="0 0 1.05">
        <geom friction="0.9" fromto="0 0 1.05 0 0 0.6" name="thigh_geom" size="0.05" type="capsule"/>
      </body>
    </body>
  </worldbody>
    <asset>
        <texture type="skybox" builtin="gradient" rgb1=".4 .5 .6" rgb2="0 0 0"
            width="100" height="100"/>
    </asset>
</mujoco>
"#;

    const HUMANOID: &str = r#"<mujoco model="humanoid">
    <compiler angle="degree" inertiafromgeom="true"/>
    <option integrator="RK4" iterations="50" solver="PGS" timestep="0.003">
        <!-- <flags solverstat="enable" energy="enable"/>-->
        <flag warmstart='enable'/>
    </option>
    <size nkey="5" nuser_geom="1"/>
    <worldbody>
        <body name="torso" pos="0 0 1.4">
            <geom fromto="0 -.07 0 0 .07 0" name='torso1' size='0.07' type="capsule"/>
            <geom
		name="head"	pos="0 0 .19"
		size = "0.09"	type="sphere"	user="258"/>
        </body>
    </worldbody>
</mujoco>
"#;

    const CHEETAH: &str = r#"<!-- Cheetah Model
    - bthigh    hinge       torque (N m)
-->
<mujoco model="cheetah">
  <size nstack="300000" nuser_geom="1"/>
  <option gravity="0 0 -9.81" timestep="0.01"/>
  <worldbody>
    <body name="torso" pos="0 0 .7">
      <geom fromto="-.5 0 0 .5 0 0" name="torso" size="0.046" type="capsule"/>
      <geom axisangle="0 1 0 .87" name="head" pos=".6 0 .1" size="0.046 .15" type="capsule"/>
      <!-- <geom name='tip'  pos='.15 0 .11' size=".1"/>-->
      <body name="bthigh" pos="-.5 0 0">
        <geom axisangle="0 1 0 -3.8" name="bthigh" pos=".1 0 -.13" size="0.046 .145" type="capsule"/>
      </body>
    </body>
  </worldbody>
</mujoco>
"#;

    const REACHER: &str = "<mujoco model=\"reacher\">\r\n\t<default>\r\n\t\t<geom contype=\"0\" friction=\"1 0.1 0.1\"/>\r\n\t</default>\r\n\t<option gravity=\"0 0 -9.81\" integrator=\"RK4\" timestep=\"0.01\"/>\r\n\t<worldbody>\r\n\t\t<!-- Arena -->\r\n\t\t<geom conaffinity=\"0\" fromto=\" .3 -.3 .01 .3  .3 .01\" name=\"sideE\" size=\".02\" type=\"capsule\"/>\r\n\t\t<geom fromto=\"0 0 0 0.1 0 0\" name=\"link0\" size=\".01\" type=\"capsule\"/>\r\n\t</worldbody>\r\n</mujoco>\r\n";

    const NO_OPTION: &str = r#"<?xml version="1.0"?>
<mujoco model='bare'>
  <worldbody>
    <geom name="ball" size="0.1" type="sphere"/>
  </worldbody>
</mujoco>
"#;

    const SNIPPETS: [(&str, &str); 5] = [
        ("hopper.xml", HOPPER),
        ("humanoid.xml", HUMANOID),
        ("half_cheetah.xml", CHEETAH),
        ("reacher.xml", REACHER),
        ("bare.xml", NO_OPTION),
    ];

    fn scale(name: &str, factor: f64) -> MjcfEdits {
        MjcfEdits {
            geom_size_scales: vec![(name.to_string(), factor)],
            gravity: None,
        }
    }

    fn gravity(g: [f64; 3]) -> MjcfEdits {
        MjcfEdits {
            geom_size_scales: Vec::new(),
            gravity: Some(g),
        }
    }

    fn error(xml: &str, edits: &MjcfEdits) -> String {
        rewrite_mjcf("t.xml", xml, edits)
            .expect_err("the rewrite should fail")
            .to_string()
    }

    /// The numbers of a geom's size, read back from a rewritten file.
    fn size_of(xml: &str, geom: &str) -> Vec<f64> {
        let outline = Outline::read("t.xml", xml).unwrap();
        let tag = &outline.geom("t.xml", geom).unwrap().tag;
        let span = tag.attr(xml, "size").unwrap().clone();
        xml[span]
            .split_ascii_whitespace()
            .map(|t| t.parse().unwrap())
            .collect()
    }

    fn option_gravity(xml: &str) -> Vec<Vec<f64>> {
        let outline = Outline::read("t.xml", xml).unwrap();
        outline
            .options
            .iter()
            .map(|o| {
                let span = o.attr(xml, "gravity").expect("gravity").clone();
                xml[span]
                    .split_ascii_whitespace()
                    .map(|t| t.parse().unwrap())
                    .collect()
            })
            .collect()
    }

    #[test]
    fn no_edits_is_byte_identical() {
        for (name, xml) in SNIPPETS {
            let out = rewrite_mjcf(name, xml, &MjcfEdits::default()).unwrap();
            assert_eq!(out, xml, "{name}");
        }
    }

    #[test]
    fn a_factor_of_one_is_byte_identical() {
        let edits = MjcfEdits {
            geom_size_scales: vec![("bthigh".into(), 1.0), ("head".into(), 1.0)],
            gravity: None,
        };
        assert_eq!(rewrite_mjcf("c.xml", CHEETAH, &edits).unwrap(), CHEETAH);
    }

    #[test]
    fn scaling_changes_only_that_size_value() {
        let out = rewrite_mjcf("hopper.xml", HOPPER, &scale("thigh_geom", 1.25)).unwrap();
        let expected = HOPPER.replacen(
            r#"name="thigh_geom" size="0.05""#,
            r#"name="thigh_geom" size="0.0625""#,
            1,
        );
        assert_ne!(expected, HOPPER);
        assert_eq!(out, expected);
    }

    #[test]
    fn scaling_every_number_keeps_the_spacing_and_leaves_pos_alone() {
        let out = rewrite_mjcf("c.xml", CHEETAH, &scale("bthigh", 2.0)).unwrap();
        let expected = CHEETAH.replacen(
            r#"pos=".1 0 -.13" size="0.046 .145""#,
            r#"pos=".1 0 -.13" size="0.092 0.29""#,
            1,
        );
        assert_ne!(expected, CHEETAH);
        assert_eq!(out, expected);

        let xml = "<mujoco><geom name=\"g\" size=\" 1\t\n 2  \"/></mujoco>";
        let out = rewrite_mjcf("t.xml", xml, &scale("g", 3.0)).unwrap();
        assert_eq!(
            out,
            "<mujoco><geom name=\"g\" size=\" 3\t\n 6  \"/></mujoco>"
        );
    }

    #[test]
    fn fromto_capsules_keep_their_fromto() {
        let out = rewrite_mjcf("r.xml", REACHER, &scale("sideE", 0.5)).unwrap();
        let expected = REACHER.replacen(
            "fromto=\" .3 -.3 .01 .3  .3 .01\" name=\"sideE\" size=\".02\"",
            "fromto=\" .3 -.3 .01 .3  .3 .01\" name=\"sideE\" size=\"0.01\"",
            1,
        );
        assert_ne!(expected, REACHER);
        assert_eq!(out, expected);
    }

    #[test]
    fn single_quotes_and_odd_whitespace_between_attributes() {
        let out = rewrite_mjcf("h.xml", HUMANOID, &scale("torso1", 2.0)).unwrap();
        assert_eq!(
            out,
            HUMANOID.replacen("name='torso1' size='0.07'", "name='torso1' size='0.14'", 1)
        );
        // `head` has newlines and tabs before its attributes and spaces around `=`.
        let out = rewrite_mjcf("h.xml", HUMANOID, &scale("head", 2.0)).unwrap();
        assert_eq!(
            out,
            HUMANOID.replacen("size = \"0.09\"", "size = \"0.18\"", 1)
        );
    }

    #[test]
    fn size_is_matched_as_a_whole_attribute_name_only() {
        let xml = r#"<mujoco><worldbody>
  <geom fontsize="9" name="g" material='size="7"' size="2" type="sphere"/>
  <geom user="size=5" name="h" size="4"></geom>
</worldbody></mujoco>"#;
        let out = rewrite_mjcf("t.xml", xml, &scale("g", 3.0)).unwrap();
        assert_eq!(out, xml.replacen(r#"size="2""#, r#"size="6""#, 1));
        // A <geom> written as a start tag with its end tag.
        let out = rewrite_mjcf("t.xml", xml, &scale("h", 0.5)).unwrap();
        assert_eq!(out, xml.replacen(r#"size="4""#, r#"size="2""#, 1));
    }

    #[test]
    fn gravity_replaces_an_existing_value() {
        let out = rewrite_mjcf("c.xml", CHEETAH, &gravity([0.0, 0.0, -4.9])).unwrap();
        assert_eq!(
            out,
            CHEETAH.replacen(r#"gravity="0 0 -9.81""#, r#"gravity="0 0 -4.9""#, 1)
        );
        assert_eq!(option_gravity(&out), vec![vec![0.0, 0.0, -4.9]]);
    }

    #[test]
    fn gravity_is_inserted_into_an_empty_option_tag() {
        let out = rewrite_mjcf("h.xml", HOPPER, &gravity([0.5, 0.0, -9.81])).unwrap();
        assert_eq!(
            out,
            HOPPER.replacen(
                r#"<option integrator="RK4""#,
                r#"<option gravity="0.5 0 -9.81" integrator="RK4""#,
                1
            )
        );
    }

    #[test]
    fn gravity_is_inserted_into_an_option_with_children() {
        let out = rewrite_mjcf("h.xml", HUMANOID, &gravity([0.0, 0.0, -12.0])).unwrap();
        assert_eq!(
            out,
            HUMANOID.replacen(
                r#"<option integrator="RK4""#,
                r#"<option gravity="0 0 -12" integrator="RK4""#,
                1
            )
        );
        // An <option> whose first attribute is on the next line.
        let xml = "<mujoco>\n<option\n\ttimestep=\"0.01\">\n<flag energy=\"enable\"/>\n</option>\n</mujoco>";
        let out = rewrite_mjcf("t.xml", xml, &gravity([1.0, 2.0, 3.0])).unwrap();
        assert_eq!(
            out,
            "<mujoco>\n<option gravity=\"1 2 3\"\n\ttimestep=\"0.01\">\n<flag energy=\"enable\"/>\n</option>\n</mujoco>"
        );
    }

    #[test]
    fn gravity_adds_an_option_when_there_is_none() {
        let out = rewrite_mjcf("b.xml", NO_OPTION, &gravity([0.0, 0.0, -1.62])).unwrap();
        assert_eq!(
            out,
            NO_OPTION.replacen(
                "<mujoco model='bare'>",
                "<mujoco model='bare'><option gravity=\"0 0 -1.62\"/>",
                1
            )
        );
        assert_eq!(option_gravity(&out), vec![vec![0.0, 0.0, -1.62]]);
    }

    #[test]
    fn gravity_and_scaling_together_keep_crlf_and_tabs() {
        let edits = MjcfEdits {
            geom_size_scales: vec![("link0".into(), 1.5), ("sideE".into(), 2.0)],
            gravity: Some([0.0, -1.0, -9.81]),
        };
        let out = rewrite_mjcf("r.xml", REACHER, &edits).unwrap();
        let expected = REACHER
            .replacen(
                "name=\"link0\" size=\".01\"",
                "name=\"link0\" size=\"0.015\"",
                1,
            )
            .replacen(
                "name=\"sideE\" size=\".02\"",
                "name=\"sideE\" size=\"0.04\"",
                1,
            )
            .replacen("gravity=\"0 0 -9.81\"", "gravity=\"0 -1 -9.81\"", 1);
        assert_eq!(out, expected);
    }

    #[test]
    fn geom_names_are_listed_in_order_without_comments() {
        assert_eq!(
            geom_names("c.xml", CHEETAH).unwrap(),
            ["torso", "head", "bthigh"]
        );
        assert_eq!(
            geom_names("h.xml", HOPPER).unwrap(),
            ["floor", "torso_geom", "thigh_geom"]
        );
        let xml = r#"<mujoco><geom name="a&amp;b" size="1"/></mujoco>"#;
        assert_eq!(geom_names("t.xml", xml).unwrap(), ["a&b"]);
        assert!(rewrite_mjcf("t.xml", xml, &scale("a&b", 2.0)).is_ok());
    }

    #[test]
    fn random_factors_scale_every_number_exactly() {
        // A small xorshift: the test needs varied factors, not a random crate.
        let mut state: u64 = 0x9e37_79b9_7f4a_7c15;
        let mut next = move || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            (state >> 11) as f64 / (1u64 << 53) as f64
        };
        let geoms = ["torso", "head", "bthigh"];
        for _ in 0..200 {
            let factors: Vec<f64> = geoms.iter().map(|_| 0.01 + 10.0 * next()).collect();
            let edits = MjcfEdits {
                geom_size_scales: geoms
                    .iter()
                    .zip(&factors)
                    .map(|(g, f)| (g.to_string(), *f))
                    .collect(),
                gravity: None,
            };
            let out = rewrite_mjcf("c.xml", CHEETAH, &edits).unwrap();
            for (geom, factor) in geoms.iter().zip(&factors) {
                let want: Vec<f64> = size_of(CHEETAH, geom).iter().map(|x| x * factor).collect();
                assert_eq!(size_of(&out, geom), want, "{geom} x {factor}");
            }
            // Scaling back by the inverse factors must leave the rest of the text as it was.
            let before = Outline::read("c.xml", CHEETAH).unwrap();
            let after = Outline::read("c.xml", &out).unwrap();
            let restore = before
                .geoms
                .iter()
                .zip(&after.geoms)
                .filter_map(|(b, a)| {
                    let b = b.tag.attr(CHEETAH, "size")?.clone();
                    let a = a.tag.attr(&out, "size")?.clone();
                    Some((a, CHEETAH[b].to_string()))
                })
                .collect();
            assert_eq!(splice(&out, restore), CHEETAH);
        }
    }

    #[test]
    fn unknown_geom_is_named_with_the_known_ones() {
        let e = error(HOPPER, &scale("shin_geom", 1.1));
        assert!(e.starts_with("t.xml: geom \"shin_geom\": "), "{e}");
        assert!(e.contains("no geom named \"shin_geom\""), "{e}");
        assert!(e.contains("known: floor, torso_geom, thigh_geom"), "{e}");

        let many: String = (0..30)
            .map(|i| format!("<geom name=\"g{i}\" size=\"1\"/>"))
            .collect();
        let e = error(&format!("<mujoco>{many}</mujoco>"), &scale("x", 2.0));
        assert!(e.contains("g11, ... (18 more)"), "{e}");
        let e = error("<mujoco/>", &scale("x", 2.0));
        assert!(e.contains("the file has no named geoms"), "{e}");
    }

    #[test]
    fn a_geom_named_twice_is_an_error() {
        let xml = r#"<mujoco><geom name="a" size="1"/><geom name="a" size="2"/></mujoco>"#;
        let e = error(xml, &scale("a", 2.0));
        assert!(
            e.contains("geom \"a\": geom name \"a\" appears 2 times"),
            "{e}"
        );
    }

    #[test]
    fn a_geom_without_size_is_an_error() {
        let xml = r#"<mujoco><geom name="a" fontsize="1" type="sphere"/></mujoco>"#;
        let e = error(xml, &scale("a", 2.0));
        assert!(e.starts_with("t.xml: geom \"a\" size: "), "{e}");
        assert!(e.contains("no size attribute"), "{e}");
    }

    #[test]
    fn a_size_that_is_not_numbers_is_an_error() {
        let xml = r#"<mujoco><geom name="a" size="0.1 big"/></mujoco>"#;
        let e = error(xml, &scale("a", 2.0));
        assert!(e.starts_with("t.xml: geom \"a\" size: "), "{e}");
        assert!(e.contains("\"big\" is not a finite number"), "{e}");
        let xml = r#"<mujoco><geom name="a" size=" "/></mujoco>"#;
        let e = error(xml, &scale("a", 2.0));
        assert!(e.contains("has no numbers"), "{e}");
        let xml = r#"<mujoco><geom name="a" size="1e300"/></mujoco>"#;
        let e = error(xml, &scale("a", 1e10));
        assert!(e.contains("overflows"), "{e}");
    }

    #[test]
    fn bad_factors_are_errors() {
        for (factor, shown) in [
            (0.0, "0"),
            (-1.5, "-1.5"),
            (f64::NAN, "NaN"),
            (f64::INFINITY, "inf"),
        ] {
            let e = error(HOPPER, &scale("thigh_geom", factor));
            assert!(e.starts_with("t.xml: geom \"thigh_geom\" size: "), "{e}");
            assert!(
                e.contains(&format!("scale factor {shown} must be finite and > 0")),
                "{e}"
            );
        }
        let twice = MjcfEdits {
            geom_size_scales: vec![("thigh_geom".into(), 1.1), ("thigh_geom".into(), 1.2)],
            gravity: None,
        };
        let e = error(HOPPER, &twice);
        assert!(
            e.contains("geom \"thigh_geom\" size: the geom is listed twice"),
            "{e}"
        );
    }

    #[test]
    fn non_finite_gravity_is_an_error() {
        for g in [[0.0, 0.0, f64::NAN], [f64::NEG_INFINITY, 0.0, -9.81]] {
            let e = error(HOPPER, &gravity(g));
            assert!(e.starts_with("t.xml: option gravity: component "), "{e}");
            assert!(e.contains("must be finite"), "{e}");
        }
        let e = error(HOPPER, &gravity([0.0, 0.0, f64::NAN]));
        assert!(e.contains("component NaN of 0 0 NaN"), "{e}");
    }

    #[test]
    fn malformed_xml_is_an_error_with_a_position() {
        let cases = [
            // A tag never closed before the end of the file.
            (
                "<mujoco>\n  <worldbody>\n",
                "line 2, column 3 (byte 11): <worldbody> is never closed",
            ),
            // A tag whose `>` is missing.
            (
                "<mujoco>\n  <geom name=\"a\" size=\"1\"\n",
                "line 2, column 3 (byte 11)",
            ),
            // Mismatched end tag.
            ("<mujoco><worldbody></mujoco>", "worldbody"),
            // A quoted value that never ends.
            ("<mujoco><geom name=\"a size=\"1\"/></mujoco>", "line 1"),
            (
                "<robot name=\"r\"/>",
                "the root element is <robot>, not <mujoco>",
            ),
            ("", "no <mujoco> root element"),
            ("<!-- only a comment -->", "no <mujoco> root element"),
            ("<mujoco/><mujoco/>", "a second root element"),
            ("hello <mujoco/>", "text outside the root element"),
            (
                "<mujoco><geom name=\"a\" size/></mujoco>",
                "without `=value`",
            ),
            ("<mujoco><geom name=a/></mujoco>", "without quotes"),
            (
                "<mujoco><geom name=\"a\" name=\"b\"/></mujoco>",
                "attribute name appears twice",
            ),
        ];
        for (xml, want) in cases {
            for edits in [MjcfEdits::default(), scale("a", 2.0)] {
                let e = error(xml, &edits);
                assert!(e.starts_with("t.xml: "), "{xml:?}: {e}");
                assert!(e.contains(want), "{xml:?}: wanted {want:?} in {e}");
            }
        }
    }

    #[test]
    fn gravity_cannot_go_into_an_empty_root() {
        let e = error("<mujoco model='m'/>", &gravity([0.0, 0.0, -9.81]));
        assert!(
            e.contains("option gravity: the root is an empty <mujoco/>"),
            "{e}"
        );
    }

    /// The real gym 0.26.2 model files, when they are on this machine.
    #[test]
    fn gym_assets_round_trip() {
        // A directory named on purpose must be there; the default cache may be absent.
        let dir = match std::env::var_os("MPCFOLIO_GYM_ASSETS") {
            Some(dir) => {
                let dir = std::path::PathBuf::from(dir);
                assert!(
                    dir.is_dir(),
                    "MPCFOLIO_GYM_ASSETS={} is no directory",
                    dir.display()
                );
                dir
            }
            None => {
                let home = std::env::var_os("HOME").unwrap_or_default();
                let dir = std::path::Path::new(&home).join(".cache/mpcfolio/gym-0.26.2");
                if !dir.is_dir() {
                    eprintln!("skipped: no {} (set MPCFOLIO_GYM_ASSETS)", dir.display());
                    return;
                }
                dir
            }
        };
        let mut files: Vec<_> = std::fs::read_dir(&dir)
            .unwrap()
            .map(|e| e.unwrap().path())
            .filter(|p| p.extension().is_some_and(|x| x == "xml"))
            .collect();
        files.sort();
        assert!(!files.is_empty(), "{} has no .xml", dir.display());
        for path in &files {
            let name = path.display().to_string();
            let xml = std::fs::read_to_string(path).unwrap();
            assert_eq!(
                rewrite_mjcf(&name, &xml, &MjcfEdits::default()).unwrap(),
                xml,
                "{name}"
            );
            assert!(!geom_names(&name, &xml).unwrap().is_empty(), "{name}");
            let out = rewrite_mjcf(&name, &xml, &gravity([0.25, 0.0, -3.5])).unwrap();
            let set = option_gravity(&out);
            assert!(!set.is_empty(), "{name}");
            assert!(set.iter().all(|g| g == &[0.25, 0.0, -3.5]), "{name}");
        }

        let path = dir.join("hopper.xml");
        let Ok(xml) = std::fs::read_to_string(&path) else {
            eprintln!("skipped the hopper check: no {}", path.display());
            return;
        };
        let out = rewrite_mjcf("hopper.xml", &xml, &scale("thigh_geom", 1.25)).unwrap();
        // The bytes that differ lie inside thigh_geom's size value and nowhere else.
        let prefix = xml
            .bytes()
            .zip(out.bytes())
            .take_while(|(a, b)| a == b)
            .count();
        let suffix = xml
            .bytes()
            .rev()
            .zip(out.bytes().rev())
            .take_while(|(a, b)| a == b)
            .count()
            .min(xml.len().min(out.len()) - prefix);
        let outline = Outline::read("hopper.xml", &xml).unwrap();
        let size = outline
            .geom("hopper.xml", "thigh_geom")
            .unwrap()
            .tag
            .attr(&xml, "size")
            .unwrap()
            .clone();
        assert!(size.start <= prefix && xml.len() - suffix <= size.end);
        assert_eq!(&xml[size.clone()], "0.05");
        let mut expected = xml.clone();
        expected.replace_range(size, "0.0625");
        assert_eq!(out, expected);
        assert_eq!(size_of(&out, "thigh_geom"), [0.0625]);
    }
}
