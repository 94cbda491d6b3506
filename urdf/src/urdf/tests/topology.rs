use super::*;

#[test]
fn topology_of_a_chain_and_a_tree() {
    let acrobot = parse(ACROBOT);
    assert_eq!(root_link(&acrobot), "world");
    assert_eq!(joint_order(&acrobot), [0, 1, 2]);
    assert_eq!(names(&actuated_joints(&acrobot)), ["shoulder", "elbow"]);
    assert_eq!(names(&children_of(&acrobot, "link1")), ["elbow"]);
    assert!(children_of(&acrobot, "link2").is_empty());
    assert!(children_of(&acrobot, "nowhere").is_empty());

    let cartpole = parse(CARTPOLE);
    assert_eq!(root_link(&cartpole), "rail");
    assert_eq!(names(&actuated_joints(&cartpole)), ["slider", "hinge"]);
    assert_eq!(cartpole.joints[0].joint_type, JointType::Prismatic);

    let walker = parse(WALKER);
    assert_eq!(root_link(&walker), "torso");
    let order: Vec<&str> = joint_order(&walker)
        .into_iter()
        .map(|j| walker.joints[j].name.as_str())
        .collect();
    assert_eq!(
        order,
        ["left_hip", "left_knee", "right_hip", "right_knee", "neck"]
    );
    assert_eq!(
        names(&actuated_joints(&walker)),
        ["left_hip", "left_knee", "right_hip", "right_knee"]
    );
    assert_eq!(
        names(&children_of(&walker, "torso")),
        ["left_hip", "right_hip", "neck"]
    );
    // Parents before children, for every joint.
    let order = joint_order(&walker);
    for (k, &j) in order.iter().enumerate() {
        let parent = &walker.joints[j].parent.link;
        if let Some(into) = walker.joints.iter().position(|i| &i.child.link == parent) {
            assert!(order[..k].contains(&into));
        }
    }
}

#[test]
fn a_missing_parent_or_child_link_is_named() {
    let text = robot(&[
        link("a"),
        link("b"),
        link("c"),
        joint("j1", "a", "b"),
        joint("j2", "ghost", "c"),
    ]);
    assert_eq!(
        error(&text),
        "t.urdf: joint \"j2\" parent: no link named \"ghost\"; known: a, b, c"
    );
    let text = robot(&[
        link("a"),
        link("b"),
        joint("j1", "a", "b"),
        joint("j2", "b", "c"),
    ]);
    assert_eq!(
        error(&text),
        "t.urdf: joint \"j2\" child: no link named \"c\"; known: a, b"
    );
}

#[test]
fn a_joint_cycle_is_named() {
    // Two links, each the child of the other: no root, a cycle.
    let text = robot(&[
        link("a"),
        link("b"),
        joint("j1", "a", "b"),
        joint("j2", "b", "a"),
    ]);
    assert_eq!(
        error(&text),
        "t.urdf: joint \"j1\": the joints form a cycle: \"j1\" (a -> b), \"j2\" (b -> a)"
    );
    // A loop apart from a proper root.
    let text = robot(&[
        link("root"),
        link("a"),
        link("b"),
        link("c"),
        joint("k", "c", "a"),
        joint("i", "a", "b"),
        joint("h", "b", "c"),
    ]);
    let e = error(&text);
    assert!(
        e.starts_with("t.urdf: joint \"k\": the joints form a cycle: "),
        "{e}"
    );
    assert!(
        e.ends_with("\"k\" (c -> a), \"i\" (a -> b), \"h\" (b -> c)"),
        "{e}"
    );
    // A joint from a link to itself.
    let text = robot(&[
        link("a"),
        link("b"),
        joint("j", "a", "b"),
        joint("self", "b", "b"),
    ]);
    let e = error(&text);
    assert!(
        e.contains("link \"b\": the link is the child of two joints"),
        "{e}"
    );
    let text = robot(&[link("a"), link("b"), joint("self", "b", "b")]);
    assert_eq!(
        error(&text),
        "t.urdf: joint \"self\": the joints form a cycle: \"self\" (b -> b)"
    );
}

#[test]
fn a_link_with_two_parents_or_two_roots_is_an_error() {
    let text = robot(&[
        link("a"),
        link("b"),
        link("c"),
        joint("j1", "a", "c"),
        joint("j2", "b", "c"),
    ]);
    assert_eq!(
        error(&text),
        "t.urdf: link \"c\": the link is the child of two joints, \"j1\" and \"j2\"; a \
             link has at most one parent joint"
    );
    let text = robot(&[link("a"), link("b"), link("c"), joint("j", "a", "b")]);
    let e = error(&text);
    assert!(
        e.starts_with("t.urdf: link \"c\": the robot has 2 root links"),
        "{e}"
    );
    assert!(e.contains("\"a\", \"c\""), "{e}");
    assert_eq!(
        error("<robot name=\"r\"/>"),
        "t.urdf: robot: the robot has no links"
    );
}

#[test]
fn names_must_be_unique() {
    let text = robot(&[link("a"), link("b"), link("a")]);
    assert_eq!(
        error(&text),
        "t.urdf: link \"a\": link name \"a\" appears 2 times"
    );
    let text = robot(&[
        link("a"),
        link("b"),
        link("c"),
        joint("j", "a", "b"),
        joint("j", "a", "c"),
    ]);
    assert_eq!(
        error(&text),
        "t.urdf: joint \"j\": joint name \"j\" appears 2 times"
    );
}
