use super::*;

fn cfg(body: &str) -> String {
    format!(
        r#"
[mqtt]
host = "127.0.0.1"
[[asset]]
name = "mill-1"
machine = "szlh420.toml"
{body}
"#
    )
}

fn parse_here(text: &str) -> Result<Settings, ConfigError> {
    from_text(
        text,
        &Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs/rotortwin.toml"),
    )
}

fn keys(e: ConfigError) -> Vec<String> {
    match e {
        ConfigError::Invalid { issues, .. } => issues.into_iter().map(|i| i.key).collect(),
        other => panic!("{other}"),
    }
}

#[test]
fn the_bundled_config_should_be_valid() {
    let s = load(&Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs/rotortwin.toml")).unwrap();
    assert_eq!(s.assets[0].name, "mill-1");
    assert_eq!(s.assets[0].sensors[0].node, 2);
    assert_eq!(s.assets[0].fixed_rpm, 300.0);
}

#[test]
fn every_error_should_be_reported_with_its_key() {
    let text = cfg(r#"
[asset.analysis]
window_samples = 1000
machine_group = 3
[[asset.sensor]]
id = "A302-0017"
topic = "a/b"
node = 40
axes = { x = "+x", q = "+y", z = "up" }
[[asset.sensor]]
id = "A302-0018"
topic = "a/b"
node = 9
axes = {}
"#);
    let k = keys(parse_here(&text).unwrap_err());
    for want in [
        "asset.1.analysis.window_samples",
        "asset.1.analysis.machine_group",
        "asset.1.sensor.1.node",
        "asset.1.sensor.1.axes.q",
        "asset.1.sensor.1.axes.z",
        "asset.1.sensor.2.topic",
        "asset.1.sensor.2.axes",
    ] {
        assert!(k.contains(&want.to_string()), "{want} missing from {k:?}");
    }
}

#[test]
fn a_misspelt_key_should_be_named_with_a_suggestion() {
    let text = cfg("[asset.speed]\nfixed_rmp = 300.0\n[[asset.sensor]]\nid=\"s\"\ntopic=\"t\"\nnode=2\naxes={x=\"+x\"}\n");
    let e = parse_here(&text).unwrap_err();
    let msg = e.to_string();
    assert!(
        msg.contains("asset.1.speed.fixed_rmp") && msg.contains("fixed_rpm"),
        "{msg}"
    );
}

#[test]
fn a_sparkplug_sensor_should_have_a_ddata_topic_naming_it() {
    let text = cfg(
        "[[asset.sensor]]\nid=\"A302-1\"\nformat=\"sparkplug-b\"\ntopic=\"spBv1.0/g/DDATA/e/A302-2\"\nnode=2\naxes={x=\"+x\"}\n",
    );
    assert_eq!(keys(parse_here(&text).unwrap_err()), vec!["asset.1.sensor.1.id"]);
}

const SENSOR: &str = "[[asset.sensor]]\nid=\"s\"\ntopic=\"t\"\nnode=2\naxes={x=\"+x\"}\n";

fn nowhere() -> PathBuf {
    PathBuf::from("/nonexistent/rotortwin-config-test/rotortwin.toml")
}

#[test]
fn parse_should_touch_no_file_and_resolve_should_report_what_it_reads() {
    // A machine file, a password file and a CA that do not exist: the pure
    // step accepts them (it reads nothing), resolve names each.
    let text = format!(
        "[mqtt]\nusername = \"u\"\npassword_file = \"pw\"\n[mqtt.tls]\nca_file = \"ca.pem\"\n\
         [[asset]]\nname = \"m\"\nmachine = \"missing.toml\"\n{SENSOR}"
    );
    let valid = parse(&text, &nowhere()).expect("the pure step reads no file");
    assert_eq!(valid.file().asset[0].machine, "missing.toml");
    let k = keys(resolve(&valid, None).unwrap_err());
    assert_eq!(
        k,
        vec![
            "mqtt.password_file",
            "mqtt.tls.ca_file",
            "asset.1.machine",
            "asset.1.speed.fixed_rpm"
        ]
    );
}

#[test]
fn the_state_directory_should_come_from_the_value_passed_to_resolve() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs/rotortwin.toml");
    let text = cfg(SENSOR);
    let valid = parse(&text, &dir).unwrap();
    let s = resolve(&valid, Some(std::ffi::OsStr::new("/var/lib/rt:/var/lib/other"))).unwrap();
    assert_eq!(s.state_dir, PathBuf::from("/var/lib/rt"));
    assert_eq!(s.cache_dir, PathBuf::from("/var/lib/rt/cache"));
    assert_eq!(s.record.dir, PathBuf::from("/var/lib/rt/recordings"));
    let s = resolve(&valid, None).unwrap();
    assert_eq!(s.state_dir, dir.parent().unwrap().join("state"));
}

#[test]
fn issues_of_both_steps_should_come_in_file_order() {
    // Pure issues around a resolve issue (the machine file) keep their places.
    let text = "[daemon]\nqueue_capacity = 1\n[[asset]]\nname = \"bad name\"\nmachine = \"missing.toml\"\n\
                [asset.analysis]\nsearch_bins = 0\n[[asset.sensor]]\nid=\"s\"\ntopic=\"t\"\nnode=0\naxes={q=\"+x\"}\n";
    let pure = keys(parse(text, &nowhere()).unwrap_err());
    assert_eq!(
        pure,
        vec![
            "daemon.queue_capacity",
            "asset.1.name",
            "asset.1.analysis.search_bins",
            "asset.1.sensor.1.axes.q"
        ]
    );
    let all = keys(from_text(text, &nowhere()).unwrap_err());
    assert_eq!(
        all,
        vec![
            "daemon.queue_capacity",
            "asset.1.name",
            "asset.1.machine",
            "asset.1.analysis.search_bins",
            "asset.1.speed.fixed_rpm",
            "asset.1.sensor.1.node",
            "asset.1.sensor.1.axes.q"
        ]
    );
}
