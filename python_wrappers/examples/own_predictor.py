"""Your own predictor in the MPC's loop, end to end: export the closed-loop training data to numpy, train a
small PyTorch predictor on it on the CPU, evaluate the MPC on it in closed loop next to the GRU,
constant-velocity and oracle rows, and plot the comparison.

    python python_wrappers/examples/own_predictor.py --out out/own_predictor

writes ``data.npz``, ``mlp.pt``, the evaluation (``results.md``, ``results.csv``, ``episodes.json``,
``distributions.png``) and ``comparison.png``. Needs torch (``requirements-dev.txt``).
"""

from __future__ import annotations

import argparse
import subprocess
import time
from pathlib import Path

import numpy as np
import torch

from lanechange_mpc.evaluate import evaluate
from lanechange_mpc.predictors import PredictionRequest

REPO = Path(__file__).resolve().parents[2]


class MlpPredictor:
    """A two-layer MLP from the TV's last ``M`` positions (relative to the last one) and its lane centre to
    its next ``F`` positions, 0.1 s apart; answers requests at any step spacing by interpolation."""

    name = "mlp"

    def __init__(self, history_len: int, future_len: int, dt_s: float, hidden: int = 128) -> None:
        self.history_len, self.future_len, self.dt_s = history_len, future_len, dt_s
        self.net = torch.nn.Sequential(
            torch.nn.Linear(2 * history_len + 1, hidden),
            torch.nn.ReLU(),
            torch.nn.Linear(hidden, hidden),
            torch.nn.ReLU(),
            torch.nn.Linear(hidden, 2 * future_len),
        )

    def features(self, histories: np.ndarray, lane_centers: np.ndarray) -> torch.Tensor:
        """Network input: flattened calibrated histories and the lane centre, both relative to the last point."""
        return torch.as_tensor(np.concatenate([histories.reshape(len(histories), -1), lane_centers[:, None]], axis=1), dtype=torch.float32)

    def predict(self, request: PredictionRequest) -> np.ndarray:
        history = request.history[-self.history_len :]
        origin = history[-1]
        lanes = request.lane_centers
        centre = lanes[np.argmin(np.abs(lanes - origin[1]))] - origin[1] if lanes.size else 0.0
        with torch.no_grad():
            out = self.net(self.features((history - origin)[None], np.array([centre]))).numpy().reshape(self.future_len, 2)
        future = np.vstack([[0.0, 0.0], out]) + origin  # row j is j * dt_s ahead
        times = np.arange(self.future_len + 1) * self.dt_s
        wanted = np.arange(1, request.steps + 1) * request.step_dt_s
        # Beyond the network's horizon: constant velocity from its last two points.
        velocity = (future[-1] - future[-2]) / self.dt_s
        extra = np.clip(wanted - times[-1], 0.0, None)[:, None]
        return np.column_stack([np.interp(wanted, times, future[:, i]) for i in range(2)]) + extra * velocity


def export_data(out: Path) -> dict[str, np.ndarray]:
    """``lanechange dataset --data closed-loop --out data.npz``: the shipped GRU's training set."""
    path = out / "data.npz"
    subprocess.run([str(REPO / "target/release/lanechange"), "dataset", "--data", "closed-loop", "--out", str(path)], check=True, capture_output=True)
    return dict(np.load(path))


def train(data: dict[str, np.ndarray], epochs: int, seed: int = 0) -> tuple[MlpPredictor, float]:
    """Adam on the mean squared error; returns the model and its test RMSE (metres)."""
    torch.manual_seed(seed)
    histories, futures = data["train_histories"], data["train_futures"]
    model = MlpPredictor(histories.shape[1], futures.shape[1], float(data["dt_s"]))
    x, y = model.features(histories, data["train_lane_centers"]), torch.as_tensor(futures.reshape(len(futures), -1))
    optimiser = torch.optim.Adam(model.net.parameters(), lr=1e-3)
    generator = torch.Generator().manual_seed(seed)
    for _ in range(epochs):
        for batch in torch.randperm(len(x), generator=generator).split(256):
            optimiser.zero_grad()
            loss = torch.nn.functional.mse_loss(model.net(x[batch]), y[batch])
            loss.backward()
            optimiser.step()
    with torch.no_grad():
        test_x = model.features(data["test_histories"], data["test_lane_centers"])
        error = model.net(test_x).numpy() - data["test_futures"].reshape(len(test_x), -1)
    return model, float(np.sqrt(np.mean(error**2)))


def plot(summaries: list[dict], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = [s["driver"] for s in summaries]
    panels = [("collision_rate", "collision rate"), ("worst_min_ellipse_value", "worst ellipse value"), ("mean_speed_m_s", "mean EV speed [m/s]")]
    fig, axes = plt.subplots(1, len(panels), figsize=(12, 3.4))
    for ax, (key, label) in zip(axes, panels):
        ax.bar(
            names, [s[key] if s[key] is not None else np.nan for s in summaries], color=["tab:red" if n == "mlp_mpc" else "tab:gray" for n in names]
        )
        ax.set_title(label, fontsize=10)
        ax.tick_params(axis="x", labelrotation=30)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv: list[str] | None = None) -> list[dict]:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--epochs", type=int, default=40)
    parser.add_argument("--episodes", type=int, default=500, help="seeded episodes per driver (plus the paper scenario)")
    parser.add_argument("--seed", type=int, default=0, help="first evaluation seed")
    parser.add_argument("--ev-mpc", default="defensive", help="MPC preset of every EV driver")
    parser.add_argument("--out", type=Path, default=Path("out/own_predictor"))
    args = parser.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    torch.set_num_threads(1)  # one small forward pass per MPC call: threads only add overhead

    started = time.perf_counter()
    data = export_data(args.out)
    model, rmse = train(data, args.epochs)
    torch.save(model.net.state_dict(), args.out / "mlp.pt")
    print(f"trained on {len(data['train_histories'])} windows in {time.perf_counter() - started:.0f} s; test RMSE {rmse:.3f} m")

    summaries = evaluate(
        ["gru_mpc", "cv_mpc", "oracle_mpc"],
        predictors={"mlp": model},
        episodes=args.episodes,
        seed=args.seed,
        sim_config={"ev_mpc": args.ev_mpc},
        out=args.out,
    )
    plot(summaries, args.out / "comparison.png")
    for s in summaries:
        print(
            f"{s['driver']:>12}: collisions {s['collision_rate']:.3f}, worst ellipse {s['worst_min_ellipse_value']:.3f}, mean speed {s['mean_speed_m_s']:.2f} m/s"
        )
    print(f"wrote {args.out}/results.md, comparison.png")
    return summaries


if __name__ == "__main__":
    main()
