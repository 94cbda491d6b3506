//! The check of the URDF text before urdf-rs reads it: attributes that must be numbers, required
//! attributes and child counts, reported with the line and column.

use super::*;

/// Number attributes urdf-rs reads: (element, attribute, how many numbers). urdf-rs skips words
/// of a list that are not numbers; [`Outline::read`] rejects them.
pub(super) const NUMBER_ATTRS: &[(&str, &str, usize)] = &[
    ("origin", "xyz", 3),
    ("origin", "rpy", 3),
    ("origin", "quat_xyzw", 4),
    ("axis", "xyz", 3),
    ("box", "size", 3),
    ("mesh", "scale", 3),
    ("color", "rgba", 4),
    ("mass", "value", 1),
    ("inertia", "ixx", 1),
    ("inertia", "ixy", 1),
    ("inertia", "ixz", 1),
    ("inertia", "iyy", 1),
    ("inertia", "iyz", 1),
    ("inertia", "izz", 1),
    ("sphere", "radius", 1),
    ("cylinder", "radius", 1),
    ("cylinder", "length", 1),
    ("capsule", "radius", 1),
    ("capsule", "length", 1),
    ("limit", "lower", 1),
    ("limit", "upper", 1),
    ("limit", "effort", 1),
    ("limit", "velocity", 1),
    ("limit", "acceleration", 1),
    ("limit", "deceleration", 1),
    ("limit", "jerk", 1),
    ("dynamics", "damping", 1),
    ("dynamics", "friction", 1),
    ("calibration", "rising", 1),
    ("calibration", "falling", 1),
    ("mimic", "multiplier", 1),
    ("mimic", "offset", 1),
    ("safety_controller", "soft_lower_limit", 1),
    ("safety_controller", "soft_upper_limit", 1),
    ("safety_controller", "k_position", 1),
    ("safety_controller", "k_velocity", 1),
];

/// Attributes urdf-rs cannot do without (`<limit velocity>` only before URDF 1.2).
pub(super) const REQUIRED_ATTRS: &[(&str, &str)] = &[
    ("link", "name"),
    ("joint", "name"),
    ("joint", "type"),
    ("material", "name"),
    ("parent", "link"),
    ("child", "link"),
    ("mass", "value"),
    ("inertia", "ixx"),
    ("inertia", "ixy"),
    ("inertia", "ixz"),
    ("inertia", "iyy"),
    ("inertia", "iyz"),
    ("inertia", "izz"),
    ("box", "size"),
    ("sphere", "radius"),
    ("cylinder", "radius"),
    ("cylinder", "length"),
    ("capsule", "radius"),
    ("capsule", "length"),
    ("mesh", "filename"),
    ("color", "rgba"),
    ("texture", "filename"),
    ("mimic", "joint"),
    ("safety_controller", "k_velocity"),
];

/// (element, child element, at least, at most) for the elements urdf-rs reads.
pub(super) const CHILD_COUNTS: &[(&str, &str, usize, usize)] = &[
    ("link", "inertial", 0, 1),
    ("inertial", "origin", 0, 1),
    ("inertial", "mass", 1, 1),
    ("inertial", "inertia", 1, 1),
    ("visual", "origin", 0, 1),
    ("visual", "geometry", 1, 1),
    ("visual", "material", 0, 1),
    ("collision", "origin", 0, 1),
    ("collision", "geometry", 1, 1),
    ("joint", "origin", 0, 1),
    ("joint", "parent", 1, 1),
    ("joint", "child", 1, 1),
    ("joint", "axis", 0, 1),
    ("joint", "limit", 0, 1),
    ("joint", "calibration", 0, 1),
    ("joint", "dynamics", 0, 1),
    ("joint", "mimic", 0, 1),
    ("joint", "safety_controller", 0, 1),
    ("material", "color", 0, 1),
    ("material", "texture", 0, 1),
];

pub(super) const SHAPES: &[&str] = &["box", "cylinder", "capsule", "sphere", "mesh"];

/// What the text check found out that the `Robot` does not tell.
pub(super) struct Outline {
    /// Links (by name) with an `<inertial>` element.
    pub(super) links_with_inertial: HashSet<String>,
}

/// One open element during the text check.
pub(super) struct Frame {
    name: String,
    /// Where its start tag begins.
    start: usize,
    /// Whether urdf-rs reads it (and so its attributes and children are checked).
    read: bool,
    /// Its child elements so far.
    children: Vec<String>,
}

impl Outline {
    /// Check the XML of a URDF file for what urdf-rs would misread or report without naming the
    /// element (see [`parse_urdf`]).
    pub(super) fn read(source_name: &str, text: &str) -> Result<Self> {
        let xml_error = |at: usize, what: &str| {
            Error::invalid(
                source_name,
                "xml",
                format!("{}: {what}", position(text, at)),
            )
        };
        let mut reader = Reader::from_str(text);
        let mut open: Vec<Frame> = Vec::new();
        // `link "name"`, `joint "name"` or `material "name"`: the element of the robot the
        // current element belongs to.
        let mut owner = String::new();
        // The name attribute of that element.
        let mut owner_name = String::new();
        let mut seen_root = false;
        let mut version_1_2 = false;
        let mut links_with_inertial = HashSet::new();
        let bom = crate::mjcf::bom_len(text);
        loop {
            let event = reader
                .read_event()
                .map_err(|e| xml_error(reader.error_position() as usize + bom, &e.to_string()))?;
            let end = reader.buffer_position() as usize + bom;
            let (tag, is_empty, start) = match &event {
                Event::Start(tag) => (tag, false, end - tag.len() - "<>".len()),
                Event::Empty(tag) => (tag, true, end - tag.len() - "</>".len()),
                Event::End(_) => {
                    let frame = open.pop().expect("quick-xml matches end tags");
                    check_children(source_name, text, &owner, &open, &frame)?;
                    continue;
                }
                Event::GeneralRef(reference) if open.is_empty() => {
                    return Err(xml_error(
                        end - reference.len() - "&;".len(),
                        "text outside the root element",
                    ));
                }
                Event::Text(chars) if open.is_empty() => {
                    let chars = String::from_utf8_lossy(chars);
                    if !chars.trim_start_matches('\u{feff}').trim().is_empty() {
                        return Err(xml_error(
                            end - chars.len(),
                            "text outside the root element",
                        ));
                    }
                    continue;
                }
                Event::Eof => break,
                _ => continue,
            };
            let name = String::from_utf8_lossy(tag.name().as_ref()).into_owned();
            let mut attrs: HashMap<String, String> = HashMap::new();
            for attr in tag.attributes() {
                let attr = attr.map_err(|e| xml_error(start, &e.to_string()))?;
                let key = String::from_utf8_lossy(attr.key.as_ref()).into_owned();
                let raw = std::str::from_utf8(&attr.value)
                    .map_err(|e| xml_error(start, &e.to_string()))?;
                let value = quick_xml::escape::unescape(raw)
                    .map_err(|e| xml_error(start, &e.to_string()))?
                    .into_owned();
                attrs.insert(key, value);
            }

            let read = match open.len() {
                0 => {
                    if seen_root {
                        return Err(xml_error(start, &format!("a second root element <{name}>")));
                    }
                    if name != "robot" {
                        return Err(xml_error(
                            start,
                            &format!("the root element is <{name}>, not <robot>"),
                        ));
                    }
                    seen_root = true;
                    version_1_2 = at_least_1_2(attrs.get("version").map(String::as_str));
                    true
                }
                1 => {
                    let read = matches!(name.as_str(), "link" | "joint" | "material");
                    if read {
                        let Some(element_name) = attrs.get("name") else {
                            return Err(Error::invalid(
                                source_name,
                                name.as_str(),
                                format!("{}: a <{name}> without a name", position(text, start)),
                            ));
                        };
                        owner = format!("{name} {element_name:?}");
                        owner_name.clone_from(element_name);
                    }
                    read
                }
                _ => {
                    let parent = open.last().expect("inside the root");
                    // urdf-rs reads only these children of a link and ignores the rest.
                    parent.read
                        && (open.len() != 2
                            || parent.name != "link"
                            || matches!(name.as_str(), "inertial" | "visual" | "collision"))
                }
            };
            if let Some(parent) = open.last_mut() {
                parent.children.push(name.clone());
            }
            if open.len() == 2 && open[1].name == "link" && name == "inertial" {
                links_with_inertial.insert(owner_name.clone());
            }
            let frame = Frame {
                name,
                start,
                read,
                children: Vec::new(),
            };
            if read && !open.is_empty() {
                check_attrs(
                    source_name,
                    text,
                    &owner,
                    &open,
                    &frame,
                    &attrs,
                    version_1_2,
                )?;
            }
            if is_empty {
                check_children(source_name, text, &owner, &open, &frame)?;
            } else {
                open.push(frame);
            }
        }
        if let Some(frame) = open.last() {
            return Err(xml_error(
                frame.start,
                &format!("<{}> is never closed", frame.name),
            ));
        }
        if !seen_root {
            return Err(Error::invalid(
                source_name,
                "xml",
                "no <robot> root element",
            ));
        }
        Ok(Outline {
            links_with_inertial,
        })
    }
}

/// The field for an element: its owner and the path below it, e.g. `link "a" visual/origin`.
pub(super) fn element_field(owner: &str, open: &[Frame], element: &str) -> String {
    if open.len() <= 1 {
        return owner.to_string();
    }
    let mut path: Vec<&str> = open[2..].iter().map(|f| f.name.as_str()).collect();
    path.push(element);
    format!("{owner} {}", path.join("/"))
}

pub(super) fn check_attrs(
    source_name: &str,
    text: &str,
    owner: &str,
    open: &[Frame],
    frame: &Frame,
    attrs: &HashMap<String, String>,
    version_1_2: bool,
) -> Result<()> {
    let element = frame.name.as_str();
    let field = element_field(owner, open, element);
    let at = position(text, frame.start);
    for &(_, attr) in REQUIRED_ATTRS.iter().filter(|(e, _)| *e == element) {
        if !attrs.contains_key(attr) {
            return Err(Error::invalid(
                source_name,
                field,
                format!("{at}: <{element}> has no {attr} attribute"),
            ));
        }
    }
    if element == "limit" && !version_1_2 && !attrs.contains_key("velocity") {
        return Err(Error::invalid(
            source_name,
            field,
            format!("{at}: <limit> has no velocity attribute (required before URDF 1.2)"),
        ));
    }
    for &(_, attr, count) in NUMBER_ATTRS.iter().filter(|(e, _, _)| *e == element) {
        let Some(value) = attrs.get(attr) else {
            continue;
        };
        let words: Vec<&str> = value.split_ascii_whitespace().collect();
        let problem = if let Some(word) = words.iter().find(|w| w.parse::<f64>().is_err()) {
            Some(format!("{word:?} is not a number"))
        } else if let Some(word) = words.iter().find(|w| overflows(w)) {
            Some(format!("{word:?} is out of range"))
        } else if words.len() != count {
            Some(format!("{} numbers where {count} belong", words.len()))
        } else {
            None
        };
        if let Some(problem) = problem {
            return Err(Error::invalid(
                source_name,
                format!("{field} {attr}"),
                format!("{at}: {attr} {value:?}: {problem}"),
            ));
        }
    }
    Ok(())
}

/// True for a URDF `version` of 1.2 or later.
pub(super) fn at_least_1_2(version: Option<&str>) -> bool {
    version.is_some_and(|v| {
        v.trim().split_once('.').is_some_and(|(major, minor)| {
            matches!(
                (major.parse::<u32>(), minor.parse::<u32>()),
                (Ok(major), Ok(minor)) if (major, minor) >= (1, 2)
            )
        })
    })
}

pub(super) fn is_version_1_2(robot: &Robot) -> bool {
    at_least_1_2(robot.version.as_deref())
}

/// A number such as `1e309` that reads as infinite without saying so (`inf` is left to the
/// checks of the quantity it gives).
pub(super) fn overflows(word: &str) -> bool {
    let spelled = word.trim_start_matches(['+', '-']).to_ascii_lowercase();
    word.parse::<f64>().is_ok_and(f64::is_infinite) && !spelled.starts_with("inf")
}

pub(super) fn check_children(
    source_name: &str,
    text: &str,
    owner: &str,
    open: &[Frame],
    frame: &Frame,
) -> Result<()> {
    if !frame.read || open.is_empty() {
        return Ok(());
    }
    let element = frame.name.as_str();
    let field = || element_field(owner, open, element);
    let at = || position(text, frame.start);
    let count = |child: &str| frame.children.iter().filter(|c| *c == child).count();
    for &(_, child, least, most) in CHILD_COUNTS.iter().filter(|(e, ..)| *e == element) {
        let n = count(child);
        if n < least {
            return Err(Error::invalid(
                source_name,
                field(),
                format!("{}: <{element}> has no <{child}>", at()),
            ));
        }
        if n > most {
            return Err(Error::invalid(
                source_name,
                field(),
                format!(
                    "{}: <{element}> has {n} <{child}> elements; at most {most}",
                    at()
                ),
            ));
        }
    }
    if element == "geometry" {
        match frame.children.as_slice() {
            [shape] if SHAPES.contains(&shape.as_str()) => {}
            [other] => {
                return Err(Error::invalid(
                    source_name,
                    field(),
                    format!(
                        "{}: <{other}> is no geometry urdf-rs knows (box, cylinder, capsule, \
                         sphere, mesh)",
                        at()
                    ),
                ))
            }
            children => {
                return Err(Error::invalid(
                    source_name,
                    field(),
                    format!(
                        "{}: <geometry> holds {} elements; it holds one shape",
                        at(),
                        children.len()
                    ),
                ))
            }
        }
    }
    Ok(())
}
