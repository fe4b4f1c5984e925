//! `--remap` covers every topic the scan reader reads, `/tf_static` too.

#[test]
fn tf_static_follows_remap_like_tf() {
    let t = stages::scan_reader::topics(&[
        "/robot/tf:=/tf".to_string(),
        "/robot/tf_static:=/tf_static".to_string(),
    ])
    .unwrap();
    assert_eq!(
        (t.tf.as_str(), t.tf_static.as_str()),
        ("/robot/tf", "/robot/tf_static")
    );
    assert_eq!(t.scan, "/scan");
    let e = stages::scan_reader::topics(&["/a:=/odom".to_string()]).unwrap_err();
    assert!(e.to_string().contains("/tf_static"), "{e}");
}
