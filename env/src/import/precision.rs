//! Full precision for the figures MuJoCo's XML writer rounds.
//!
//! MuJoCo 3.17's writer prints every number with 6 significant digits. The
//! public models carry a few figures with more (the XM430 servos' control
//! range ±3.141592, ranges of ±1.308996 and 2.268928, many body offsets and
//! inertials), so a written model would differ from its source in the 7th
//! digit. The import promises joint ranges and servo gains *equal* to the
//! source's, so after writing it puts the spec's own values back, printed so
//! that they read back bit for bit (Rust's shortest round-trip form).
//!
//! The writer's output is regular (one element per line, attributes in
//! `name="value"` form), so this is a line-by-line rewrite of the attributes
//! the writer chose to write, with no change of structure:
//! - in `<default>` classes: the `<joint>` and actuator lines, from that
//!   class's defaults;
//! - named `<body>`, `<joint>`, `<site>` elements, and each body's
//!   `<inertial>`, from the spec element of that name;
//! - named actuators in `<actuator>`, from the spec actuator of that name.
//!
//! Geom sizes and placements are the import's own fits and stay at 6 digits
//! (0.1 µm at these scales). Unnamed elements are left as written.

use mujoco_rs::mujoco_c::mjtOrientation;
use mujoco_rs::prelude::*;
use mujoco_rs::wrappers::mj_editing::{MjsActuator, MjsJoint};

/// Tags MuJoCo writes actuators with.
const ACTUATOR_TAGS: [&str; 10] = [
    "general",
    "motor",
    "position",
    "velocity",
    "intvelocity",
    "damper",
    "cylinder",
    "muscle",
    "adhesion",
    "dcmotor",
];

/// Rewrites the numeric attributes listed in the module docs with the
/// spec's values at full precision.
pub fn restore(xml: &str, spec: &MjSpec) -> String {
    let mut classes: Vec<String> = Vec::new();
    let mut bodies: Vec<String> = Vec::new();
    let mut in_actuator = false;
    let mut out = String::with_capacity(xml.len() + 1024);
    for line in xml.lines() {
        let trimmed = line.trim_start();
        let tag = trimmed
            .strip_prefix('<')
            .map(|t| {
                t.split(|c: char| c.is_whitespace() || c == '>' || c == '/')
                    .next()
                    .unwrap_or("")
            })
            .unwrap_or("");
        let closes_itself = trimmed.ends_with("/>");
        let name = attribute(trimmed, "name");
        let mut values: Vec<(&str, Vec<f64>)> = Vec::new();
        match tag {
            "default" => classes.push(attribute(trimmed, "class").unwrap_or("main").to_string()),
            "actuator" => in_actuator = true,
            "body" => {
                if let Some(b) = name.and_then(|n| spec.body(n)) {
                    values.push(("pos", b.pos().to_vec()));
                    if b.alt().type_ == mjtOrientation::mjORIENTATION_QUAT {
                        values.push(("quat", b.quat().to_vec()));
                    }
                }
                if !closes_itself {
                    bodies.push(name.unwrap_or("").to_string());
                }
            }
            "inertial" => {
                if let Some(b) = bodies.last().and_then(|n| spec.body(n)) {
                    values.push(("pos", b.ipos().to_vec()));
                    values.push(("mass", vec![b.mass()]));
                    values.push(("diaginertia", b.inertia().to_vec()));
                    if b.ialt().type_ == mjtOrientation::mjORIENTATION_QUAT {
                        values.push(("quat", b.iquat().to_vec()));
                    }
                }
            }
            "site" => {
                if let Some(s) = name.and_then(|n| spec.site(n)) {
                    values.push(("pos", s.pos().to_vec()));
                    values.push(("size", s.size().to_vec()));
                    if s.alt().type_ == mjtOrientation::mjORIENTATION_QUAT {
                        values.push(("quat", s.quat().to_vec()));
                    }
                }
            }
            "joint" => {
                if let Some(class) = classes.last() {
                    if let Some(d) = spec.default(class) {
                        joint_values(d.joint(), &mut values);
                    }
                } else if let Some(j) = name.and_then(|n| spec.joint(n)) {
                    joint_values(j, &mut values);
                }
            }
            t if ACTUATOR_TAGS.contains(&t) => {
                if let Some(class) = classes.last() {
                    if let Some(d) = spec.default(class) {
                        actuator_values(d.actuator(), &mut values);
                    }
                } else if in_actuator && let Some(a) = name.and_then(|n| spec.actuator(n)) {
                    actuator_values(a, &mut values);
                }
            }
            _ => {}
        }
        if trimmed.starts_with("</default>") {
            classes.pop();
        } else if trimmed.starts_with("</body>") {
            bodies.pop();
        } else if trimmed.starts_with("</actuator>") {
            in_actuator = false;
        } else if tag == "default" && closes_itself {
            classes.pop();
        }
        let mut line = line.to_string();
        for (attr, v) in values {
            line = replace_numbers(&line, attr, &v);
        }
        out.push_str(&line);
        out.push('\n');
    }
    out
}

fn joint_values<C>(j: &MjsJoint<C>, values: &mut Vec<(&'static str, Vec<f64>)>) {
    values.extend([
        ("pos", j.pos().to_vec()),
        ("axis", j.axis().to_vec()),
        ("range", j.range().to_vec()),
        ("damping", j.damping().to_vec()),
        ("stiffness", j.stiffness().to_vec()),
        ("armature", vec![j.armature()]),
        ("frictionloss", vec![j.frictionloss()]),
        ("springref", vec![j.springref()]),
        ("ref", vec![*j.ref_()]),
        ("margin", vec![j.margin()]),
        ("actuatorfrcrange", j.actfrcrange().to_vec()),
    ]);
}

fn actuator_values<C>(a: &MjsActuator<C>, values: &mut Vec<(&'static str, Vec<f64>)>) {
    values.extend([
        ("gear", a.gear().to_vec()),
        ("gainprm", a.gainprm().to_vec()),
        ("biasprm", a.biasprm().to_vec()),
        ("dynprm", a.dynprm().to_vec()),
        ("ctrlrange", a.ctrlrange().to_vec()),
        ("forcerange", a.forcerange().to_vec()),
        ("actrange", a.actrange().to_vec()),
        ("lengthrange", a.lengthrange().to_vec()),
    ]);
}

/// The value of attribute `name` in an element line.
fn attribute<'a>(line: &'a str, name: &str) -> Option<&'a str> {
    let key = format!(" {name}=\"");
    let start = line.find(&key)? + key.len();
    let len = line[start..].find('"')?;
    Some(&line[start..start + len])
}

/// Replaces the numbers of attribute `attr` (as many as were written) by
/// the leading entries of `values`.
fn replace_numbers(line: &str, attr: &str, values: &[f64]) -> String {
    let key = format!(" {attr}=\"");
    let Some(at) = line.find(&key) else {
        return line.to_string();
    };
    let start = at + key.len();
    let Some(len) = line[start..].find('"') else {
        return line.to_string();
    };
    let written: Vec<&str> = line[start..start + len].split_whitespace().collect();
    let all_numbers = written.iter().all(|w| w.parse::<f64>().is_ok());
    if !all_numbers || written.len() > values.len() {
        return line.to_string();
    }
    let exact: Vec<String> = values[..written.len()]
        .iter()
        .map(|v| format!("{v}"))
        .collect();
    format!(
        "{}{}{}",
        &line[..start],
        exact.join(" "),
        &line[start + len..]
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ranges_and_gains_come_back_exactly() {
        let xml = r#"<mujoco>
  <compiler angle="radian"/>
  <default>
    <default class="xm430">
      <joint damping="1.0843217" armature="0.045"/>
      <position kp="21.123456" ctrlrange="-3.141592 3.141592" forcerange="-5 5"/>
    </default>
  </default>
  <worldbody>
    <body name="b" pos="0.0123456789 0 1">
      <freejoint name="root"/>
      <geom size="0.1"/>
      <body name="c" pos="0 0.100000001 0">
        <inertial pos="0.01234567 0 0" mass="0.123456789" diaginertia="1.2345678e-4 1e-4 1e-4"/>
        <joint name="j" class="xm430" axis="0 1 0" range="-1.308996 2.268928"/>
        <geom size="0.05"/>
      </body>
    </body>
  </worldbody>
  <actuator>
    <position name="a" class="xm430" joint="j" ctrlrange="-1.308996 2.2689280"/>
  </actuator>
</mujoco>"#;
        let mut spec = MjSpec::from_xml_string(xml).unwrap();
        spec.compile().unwrap();
        let written = crate::sim::canonical_xml(&spec).unwrap();
        assert!(written.contains("3.14159 "), "the writer rounds: {written}");
        let fixed = restore(&written, &spec);
        for figure in [
            "3.141592",
            "1.308996",
            "2.268928",
            "21.123456",
            "1.0843217",
            "0.123456789",
            "0.0123456789",
        ] {
            assert!(fixed.contains(figure), "{figure} missing in {fixed}");
        }
        let mut back = MjSpec::from_xml_string(&fixed).unwrap();
        let a = spec.compile().unwrap();
        let b = back.compile().unwrap();
        assert_eq!(a.jnt_range(), b.jnt_range());
        assert_eq!(a.actuator_ctrlrange(), b.actuator_ctrlrange());
        assert_eq!(a.actuator_gainprm(), b.actuator_gainprm());
        assert_eq!(a.actuator_biasprm(), b.actuator_biasprm());
        assert_eq!(a.dof_damping(), b.dof_damping());
        assert_eq!(a.body_mass(), b.body_mass());
        assert_eq!(a.body_pos(), b.body_pos());
    }
}
