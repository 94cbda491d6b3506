//! Repairs of urdf-rs's serialised text (see the module documentation of `write_urdf`).

use super::*;

/// Rewrite urdf-rs's output `xml` of `robot` (whose textures were taken out, in the order urdf-rs
/// writes materials): leave out all-zero inertials and all-zero limits of joints that need none,
/// write `<link/>` for links left empty, put the textures back, add an XML declaration.
pub(super) fn tidy(
    xml: &str,
    robot: &Robot,
    textures: &[Option<String>],
) -> std::result::Result<String, String> {
    let mut reader = Reader::from_str(xml);
    reader.config_mut().trim_text(true);
    let mut out = Writer::new_with_indent(Vec::new(), b' ', 2);
    let io = |e: std::io::Error| e.to_string();
    out.write_event(Event::Decl(BytesDecl::new("1.0", None, None)))
        .map_err(io)?;
    // Element names from the root down to the current element.
    let mut open: Vec<Vec<u8>> = Vec::new();
    let (mut links, mut joints, mut materials) = (0usize, 0usize, 0usize);
    // A `<link>` start tag not yet written: it becomes `<link/>` if nothing follows inside.
    let mut pending: Option<BytesStart<'static>> = None;
    loop {
        let event = reader.read_event().map_err(|e| e.to_string())?;
        let (tag, is_empty) = match event {
            Event::Start(tag) => (tag, false),
            Event::Empty(tag) => (tag, true),
            Event::End(end) => {
                let in_link = open.len() == 2 && open[1] == b"link";
                open.pop();
                match pending.take() {
                    Some(link) if in_link => out.write_event(Event::Empty(link)),
                    Some(link) => {
                        out.write_event(Event::Start(link)).map_err(io)?;
                        out.write_event(Event::End(end))
                    }
                    None => out.write_event(Event::End(end)),
                }
                .map_err(io)?;
                continue;
            }
            Event::Eof => break,
            Event::Text(text) if text.is_empty() => continue,
            other => {
                if let Some(link) = pending.take() {
                    out.write_event(Event::Start(link)).map_err(io)?;
                }
                out.write_event(other).map_err(io)?;
                continue;
            }
        };
        let name = tag.name().as_ref().to_vec();
        let top = open.get(1).map(Vec::as_slice);
        let skip = match (open.len(), top, name.as_slice()) {
            (2, Some(b"link"), b"inertial") => is_absent(&robot.links[links - 1].inertial),
            (2, Some(b"joint"), b"limit") => {
                let joint = &robot.joints[joints - 1];
                !matches!(joint.joint_type, JointType::Revolute | JointType::Prismatic)
                    && joint.limit == JointLimit::default()
            }
            _ => false,
        };
        if skip {
            if !is_empty {
                reader.read_to_end(tag.name()).map_err(|e| e.to_string())?;
            }
            continue;
        }
        if let Some(link) = pending.take() {
            out.write_event(Event::Start(link)).map_err(io)?;
        }
        match (open.len(), name.as_slice()) {
            (1, b"link") => links += 1,
            (1, b"joint") => joints += 1,
            _ => {}
        }
        if name == b"material" {
            let texture = textures.get(materials).cloned().flatten();
            materials += 1;
            if let Some(filename) = texture {
                let texture =
                    BytesStart::new("texture").with_attributes([("filename", filename.as_str())]);
                out.write_event(Event::Start(tag.borrow())).map_err(io)?;
                out.write_event(Event::Empty(texture)).map_err(io)?;
                if is_empty {
                    out.write_event(Event::End(BytesEnd::new("material")))
                        .map_err(io)?;
                } else {
                    open.push(name);
                }
                continue;
            }
        }
        if is_empty {
            out.write_event(Event::Empty(tag)).map_err(io)?;
        } else if open.len() == 1 && name == b"link" {
            pending = Some(tag.into_owned());
            open.push(name);
        } else {
            out.write_event(Event::Start(tag)).map_err(io)?;
            open.push(name);
        }
    }
    if materials != textures.len() {
        return Err(format!(
            "{materials} <material> elements for {} materials",
            textures.len()
        ));
    }
    let mut text = String::from_utf8(out.into_inner()).map_err(|e| e.to_string())?;
    text.push('\n');
    Ok(text)
}
