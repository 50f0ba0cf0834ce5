"""Independent reference computations the tests compare the package against."""
import numpy as np

from robust_oracle import sampson_angular


def seed_form_cost(C, R, t) -> float:
    """x^T C x with x = vec(R) (x) t-block ordering of X = r t^T (seed eq. 7): the 27x27 form."""
    x = np.kron(t, R.reshape(-1, order="F"))
    return float(x @ C @ x)


def sampson_many(f1, f2, Es) -> np.ndarray:
    """(k, N) angular Sampson errors of k hypotheses, one sampson_angular call each."""
    return np.stack([sampson_angular(f1, f2, E) for E in Es]).reshape(len(Es), len(f1))
