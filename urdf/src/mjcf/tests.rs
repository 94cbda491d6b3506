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
    let xml =
        "<mujoco>\n<option\n\ttimestep=\"0.01\">\n<flag energy=\"enable\"/>\n</option>\n</mujoco>";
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

/// A leading byte-order mark (editors on some systems write one) shifts quick-xml's positions;
/// the splice must still land on the attribute, and the mark stays.
#[test]
fn a_byte_order_mark_is_kept_and_does_not_shift_the_splice() {
    let xml = "\u{feff}<!-- c -->\n<mujoco><option gravity=\"0 0 -9.81\"/><worldbody>\
               <geom name=\"g\" type=\"sphere\" size=\"0.1\"/></worldbody></mujoco>\n";
    let out = rewrite_mjcf("bom.xml", xml, &gravity([0.0, 0.0, -4.9])).unwrap();
    assert!(out.starts_with('\u{feff}'), "{out}");
    assert_eq!(option_gravity(&out), vec![vec![0.0, 0.0, -4.9]]);
    let out = rewrite_mjcf("bom.xml", xml, &scale("g", 2.0)).unwrap();
    assert_eq!(size_of(&out, "g"), vec![0.2]);
    assert_eq!(out.replace("0.2", "0.1"), xml);
}
