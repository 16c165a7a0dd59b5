"""BatchedKalmanFilter against filterpy's KalmanFilter, track by track."""
import numpy as np
import pytest

from mono3d_plugins.prt.kalman import BatchedKalmanFilter


def sort_model():
    """SORT's 7-state model (PRT Sec. III-D): the matrices as filterpy's reference sets them."""
    transition = np.eye(7)
    transition[[0, 1, 2], [4, 5, 6]] = 1.
    return dict(transition=transition, dim_measurement=4,
                process_noise=np.diag([1., 1., 1., 1., 1e-2, 1e-2, 1e-4]),
                measurement_noise=np.diag([1., 1., 10., 10.]),
                initial_covariance=np.diag([10., 10., 10., 10., 1e4, 1e4, 1e4]))


def test_matches_filterpy_step_by_step():
    kalman = pytest.importorskip('filterpy.kalman')
    rng = np.random.default_rng(0)
    model = sort_model()
    batched = BatchedKalmanFilter(**model)
    first = rng.uniform(10, 100, size=(3, 4))
    batched.append(first)
    references = []
    for z in first:
        kf = kalman.KalmanFilter(dim_x=7, dim_z=4)
        kf.F = model['transition']
        kf.H = np.eye(4, 7)
        kf.Q, kf.R, kf.P = model['process_noise'], model['measurement_noise'], \
            model['initial_covariance'].copy()
        kf.x[:4, 0] = z
        references.append(kf)
    for _ in range(6):
        batched.predict()
        for kf in references:
            kf.predict()
        rows = np.sort(rng.choice(3, size=2, replace=False))  # a different pair each step
        z = rng.uniform(10, 100, size=(2, 4))
        batched.update(rows, z)
        for row, measurement in zip(rows, z):
            references[row].update(measurement)
        for row, kf in enumerate(references):
            np.testing.assert_allclose(batched.x[row], kf.x[:, 0], rtol=1e-12, atol=1e-9)
            np.testing.assert_allclose(batched.P[row], kf.P, rtol=1e-12, atol=1e-9)


def test_transform_keep_and_append():
    model = sort_model()
    kf = BatchedKalmanFilter(**model)
    kf.append(np.array([[1., 2., 3., 4.], [5., 6., 7., 8.]]))
    np.testing.assert_array_equal(kf.x[1], [5., 6., 7., 8., 0., 0., 0.])
    np.testing.assert_array_equal(kf.P[0], model['initial_covariance'])
    linear = np.eye(7) * 2.
    kf.transform(linear, np.arange(7.))
    np.testing.assert_array_equal(kf.x[0], [2., 5., 8., 11., 4., 5., 6.])
    np.testing.assert_array_equal(kf.P[0], 4. * model['initial_covariance'])
    kf.keep(np.array([False, True]))
    assert len(kf) == 1 and kf.x[0, 0] == 10.
