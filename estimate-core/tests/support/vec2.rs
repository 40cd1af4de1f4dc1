//! A test-only manifold: the plane R² as the translation group (composition is addition).

use estimate_manifold::{LieGroup, Manifold};
use nalgebra::{Matrix2, Matrix3, SMatrix, SVector, Vector2};

/// A point of R², a Lie group under addition.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct V2(pub Vector2<f64>);

impl V2 {
    pub fn new(x: f64, y: f64) -> Self {
        V2(Vector2::new(x, y))
    }
}

impl Manifold<2> for V2 {
    fn plus(&self, delta: &SVector<f64, 2>) -> Self {
        V2(self.0 + delta)
    }

    fn minus(&self, other: &Self) -> SVector<f64, 2> {
        self.0 - other.0
    }
}

impl LieGroup<2> for V2 {
    type Point = Vector2<f64>;
    type ActJacobian = Matrix2<f64>;
    type PointJacobian = Matrix2<f64>;
    type Matrix = Matrix3<f64>;
    const NAME: &'static str = "V2";

    fn identity() -> Self {
        V2(Vector2::zeros())
    }
    fn compose(&self, other: &Self) -> Self {
        V2(self.0 + other.0)
    }
    fn inverse(&self) -> Self {
        V2(-self.0)
    }
    fn exp(xi: &SVector<f64, 2>) -> Self {
        V2(*xi)
    }
    fn log(&self) -> SVector<f64, 2> {
        self.0
    }
    fn act(&self, point: &Vector2<f64>) -> Vector2<f64> {
        point + self.0
    }
    fn act_jac(&self, point: &Vector2<f64>) -> (Vector2<f64>, Matrix2<f64>, Matrix2<f64>) {
        (self.act(point), Matrix2::identity(), Matrix2::identity())
    }
    fn adjoint(&self) -> SMatrix<f64, 2, 2> {
        Matrix2::identity()
    }
    fn hat(xi: &SVector<f64, 2>) -> Matrix3<f64> {
        Matrix3::new(0.0, 0.0, xi.x, 0.0, 0.0, xi.y, 0.0, 0.0, 0.0)
    }
    fn vee(m: &Matrix3<f64>) -> SVector<f64, 2> {
        Vector2::new(m[(0, 2)], m[(1, 2)])
    }
    fn to_matrix(&self) -> Matrix3<f64> {
        Matrix3::new(1.0, 0.0, self.0.x, 0.0, 1.0, self.0.y, 0.0, 0.0, 1.0)
    }
    fn right_jacobian(_: &SVector<f64, 2>) -> SMatrix<f64, 2, 2> {
        Matrix2::identity()
    }
    fn right_jacobian_inv(_: &SVector<f64, 2>) -> SMatrix<f64, 2, 2> {
        Matrix2::identity()
    }
    fn normalized(&self) -> Self {
        *self
    }
}
