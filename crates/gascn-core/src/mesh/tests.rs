use super::*;

fn unit_square() -> TriMesh {
    TriMesh::new(
        vec![
            [0.0, 0.0, 0.0],
            [1.0, 0.0, 0.0],
            [1.0, 1.0, 0.0],
            [0.0, 1.0, 0.0],
        ],
        vec![[0, 1, 2], [0, 2, 3]],
    )
    .unwrap()
}

#[test]
fn area_normal_and_bounds() {
    let m = unit_square();
    assert!((m.area() - 1.0).abs() < 1e-12);
    assert_eq!(m.face_normal(0), [0.0, 0.0, 1.0]);
    assert_eq!(m.bounds(), Some(([0.0; 3], [1.0, 1.0, 0.0])));
}

#[test]
fn rejects_bad_indices_and_non_finite_vertices() {
    assert!(matches!(
        TriMesh::new(vec![[0.0; 3]; 2], vec![[0, 1, 2]]),
        Err(Error::InvalidArgument { .. })
    ));
    assert!(matches!(
        TriMesh::new(vec![[f32::NAN, 0.0, 0.0]], vec![]),
        Err(Error::NonFinite { .. })
    ));
}

#[test]
fn drops_degenerate_and_appends() {
    let mut m = unit_square();
    m.vertices.push([2.0, 0.0, 0.0]);
    m.triangles.push([0, 1, 4]); // collinear
    m.triangles.push([1, 1, 2]); // repeated index
    assert_eq!(m.drop_degenerate(), 2);
    assert_eq!(m.len(), 2);
    let other = unit_square();
    m.append(&other);
    assert_eq!(m.len(), 4);
    assert_eq!(m.triangles[2], [5, 6, 7]);
    assert!((m.area() - 2.0).abs() < 1e-12);
    m.flip();
    assert_eq!(m.face_normal(0), [0.0, 0.0, -1.0]);
}
