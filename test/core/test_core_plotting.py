"""The learning-curve PNG shows what adds information: the return only where it is not the
success rate again, the discriminator and the critic where the metrics hold their statistics."""
from PIL import Image

from dac_ros.plotting import learning_curve_panels, plot_learning_curve


def evaluations(dense: bool) -> list[dict]:
    rates = [0.0, 0.2, 0.6, 0.9]
    return [{"kind": "eval", "env_steps": 100 * i, "success_rate": s, "mean_return": 7.5 * s + 3 * dense}
            for i, s in enumerate(rates)]


def training_rows() -> list[dict]:
    rows = [{"kind": "episode", "env_steps": 10 * i, "return": 0.0, "logit_spread": 0.01 * i, "q": -0.1 * i,
             "absorbing_reward": 0.5, "absorbing_q": 1.0 + 0.01 * i} for i in range(1, 200)]
    return rows + [{"kind": "checkpoint", "env_steps": 2000}]


def test_a_sparse_reward_shows_the_discriminator_and_the_critic_instead_of_the_return_again():
    sparse = [{**r, "mean_return": r["success_rate"]} for r in evaluations(dense=False)]
    assert learning_curve_panels(sparse, training_rows()) == ["success", "discriminator", "critic"]


def test_a_dense_reward_keeps_its_return():
    assert learning_curve_panels(evaluations(dense=True)) == ["success", "return"]
    assert learning_curve_panels(evaluations(dense=True), training_rows()) == [
        "success", "return", "discriminator", "critic"]


def test_plain_td3_rows_give_the_critic_only():
    td3 = [{"kind": "episode", "env_steps": 10 * i, "q": 0.5 * i} for i in range(20)]
    sparse = [{**r, "mean_return": r["success_rate"]} for r in evaluations(dense=False)]
    assert learning_curve_panels(sparse, td3) == ["success", "critic"]


def test_the_curve_is_a_png_as_wide_as_its_panels(tmp_path):
    one, four = tmp_path / "one.png", tmp_path / "four.png"
    sparse = [{**r, "mean_return": r["success_rate"]} for r in evaluations(dense=False)]
    plot_learning_curve(sparse, one, "sparse, no training rows")
    plot_learning_curve(evaluations(dense=True), four, "dense", training=training_rows() + sparse)
    with Image.open(one) as a, Image.open(four) as b:
        assert a.format == b.format == "PNG"
        assert b.size[0] > 3 * a.size[0] and b.size[1] == a.size[1]
