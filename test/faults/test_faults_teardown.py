"""A node whose middleware teardown hangs still exits, with its own status.

The hang this guards against happens inside rclpy calls that hold the GIL, so each case here
blocks the same way: a C call made through ``ctypes.PyDLL``, which keeps the GIL, and never
returns. A watchdog written as a Python thread or a signal handler could not run then, and these
processes would hang until the harness killed them."""
from __future__ import annotations

import subprocess
import sys
import textwrap

# Ends only when something outside Python ends the process: pause() with the GIL held.
HANG = "import ctypes; ctypes.PyDLL(None).pause()"
#: A bound on each child process, far above the limits they set (a hang guard, not a timing).
CHILD_TIMEOUT_S = 120


def run_child(body: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-c", textwrap.dedent(body)], capture_output=True, text=True,
                          timeout=CHILD_TIMEOUT_S)


def test_a_hang_under_the_limit_exits_with_the_status_given_and_says_where():
    done = run_child(f"""
        from dac_kuka_sim.teardown import time_limit
        print("closing", flush=True)
        with time_limit(3, seconds=1.0):
            {HANG}
        print("never")
    """)
    assert done.returncode == 3, done.stderr
    assert done.stdout.splitlines() == ["closing"]
    assert "Timeout" in done.stderr and "<string>" in done.stderr, done.stderr  # the stuck line's stack


def test_a_block_that_returns_cancels_the_limit():
    done = run_child("""
        import time
        from dac_kuka_sim.teardown import time_limit
        with time_limit(3, seconds=0.5):
            pass
        time.sleep(1.5)  # past the limit: the process must still be running
        print("still here", flush=True)
    """)
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == "still here"
    assert "Timeout" not in done.stderr


class_node = """
    from dac_kuka_sim.teardown import close_ros

    class HangingNode:
        def destroy_node(self):
            {hang}

    class Context:
        def try_shutdown(self):
            pass
"""


def test_close_ros_exits_with_the_nodes_status_when_destroying_it_hangs():
    done = run_child(class_node.format(hang=HANG) + """
    close_ros(HangingNode(), Context(), status=0, seconds=1.0)
    print("never")
    """)
    assert done.returncode == 0, done.stderr
    assert "never" not in done.stdout
    assert "destroy_node" in done.stderr  # where it hung


def test_close_ros_exits_1_when_it_closes_after_an_error():
    done = run_child(class_node.format(hang=HANG) + """
    try:
        raise RuntimeError("a bug in a callback")
    finally:
        close_ros(HangingNode(), Context(), status=0, seconds=1.0)
    """)
    assert done.returncode == 1, done.stderr
    assert "destroy_node" in done.stderr


def test_close_ros_closes_a_real_node_and_context():
    done = run_child("""
        import rclpy
        from rclpy.context import Context
        from dac_kuka_sim.teardown import close_ros

        context = Context()
        rclpy.init(context=context)
        node = rclpy.create_node("teardown_probe", context=context)
        node.create_publisher(__import__("std_msgs.msg").msg.String, "teardown_probe", 1)
        close_ros(node, context, status=5)
        print("closed", context.ok(), flush=True)
    """)
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == "closed False"
