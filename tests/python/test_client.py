"""PythonClient: the lit_serve module against a real lit-server on loopback (ctest runs this file).

Each chunk is compared with the engine run directly on the same observation (lit-infer, PNG files written here),
the error paths raise with the server's message, concurrent callers get their own replies, and the action broker
hands out the chunk's actions in order.
"""
import os
import struct
import subprocess
import sys
import tempfile
import threading
import time
import unittest
import zlib

import numpy as np

import lit_serve

SERVER = os.environ["LIT_SERVER_BIN"]
INFER = os.environ["LIT_INFER_BIN"]
CHECKPOINT = "models/default.safetensors"
DOMAIN = 178
INSTRUCTION = "put the red cube on the plate"


def write_png(path, rgb):
    """a minimal 8-bit RGB PNG (no filter), so the engine reads exactly these pixels"""
    h, w, _ = rgb.shape
    raw = b"".join(b"\x00" + rgb[y].tobytes() for y in range(h))
    def chunk(kind, data):
        return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data) & 0xFFFFFFFF)
    with open(path, "wb") as f:
        f.write(b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, 8, 2, 0, 0, 0))
                + chunk(b"IDAT", zlib.compress(raw)) + chunk(b"IEND", b""))


def observation(seed):
    rng = np.random.default_rng(seed)
    images = {cam: rng.integers(0, 256, (64, 64, 3), dtype=np.uint8) for cam in ("agentview", "wrist")}
    state = np.array([-0.15, 0.0, 0.25, 0.0, 0.0, 0.0, 0.01 * (seed % 4), -0.01], dtype=np.float32)
    return images, state


def engine_chunk(tmp, images, state, seed):
    """the chunk lit-infer prints for the same observation (4 decimals)"""
    args = [INFER, "--checkpoint", CHECKPOINT, "--instruction", INSTRUCTION, "--seed", str(seed), "--threads", "1",
            "--state", ",".join(f"{x:.9g}" for x in state)]
    for cam, rgb in images.items():
        path = os.path.join(tmp, f"{cam}_{seed}.png")
        write_png(path, rgb)
        args += ["--image", f"{cam}={path}"]
    out = subprocess.run(args, check=True, capture_output=True, text=True).stdout
    rows = [line.split("=")[1].split() for line in out.splitlines() if line.strip().startswith("a[")]
    return np.array(rows, dtype=np.float32)


class PythonClient(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        cls.tmp = tempfile.TemporaryDirectory()
        env = dict(os.environ, OMP_NUM_THREADS="1")
        cls.server = subprocess.Popen([SERVER, "--config", "configs/server.yaml", "--domain", str(DOMAIN), "--http-port", "0",
                                       "--repository", cls.tmp.name, "--model", "default=" + CHECKPOINT,
                                       "--log-level", "warn",
                                       # fp32, as the chunks it is compared with (the shipped auto may serve bf16)
                                       "--set", "models.precision=fp32"], env=env)
        cls.client = lit_serve.Client(vendor="fastdds", domain=DOMAIN, timeout_s=10.0,
                                      fastdds_profiles="configs/qos/fastdds_loopback.xml")
        if not cls.client.wait_for_server(30.0):
            cls.server.kill()
            raise RuntimeError("no lit-server")

    @classmethod
    def tearDownClass(cls):
        cls.server.terminate()
        cls.server.wait(30)
        cls.tmp.cleanup()

    def test_metadata_names_the_model_shape(self):
        m = self.client.metadata()
        self.assertEqual(m["name"], "default")
        self.assertEqual(sorted(m["cameras"]), ["agentview", "wrist"])
        self.assertEqual((m["image_size"], m["state_dim"], m["action_dim"], m["horizon"]), (64, 8, 7, 8))
        with self.assertRaises(RuntimeError):
            self.client.metadata("no_such_model")

    def test_chunk_equals_the_engine_on_the_same_observation(self):
        for seed in (1, 2):
            images, state = observation(seed)
            r = self.client.infer(images=images, instruction=INSTRUCTION, state=state, seed=seed)
            self.assertEqual(r.status, "OK")
            self.assertEqual(r.actions.shape, (8, 7))
            self.assertEqual(r.actions.dtype, np.float32)
            self.assertEqual(r.goal_pose.shape, (8,))
            self.assertEqual(len(r.version), 16)
            self.assertGreater(r.latency_ms, 0.0)
            np.testing.assert_allclose(r.actions, engine_chunk(self.tmp.name, images, state, seed), atol=2e-4)

    def test_errors_raise_with_the_servers_message(self):
        images, state = observation(3)
        with self.assertRaisesRegex(RuntimeError, "INVALID_ARGUMENT.*state"):
            self.client.infer(images=images, instruction=INSTRUCTION, state=state[:5])
        with self.assertRaisesRegex(RuntimeError, "INVALID_ARGUMENT.*wrist"):
            self.client.infer(images={"agentview": images["agentview"]}, instruction=INSTRUCTION, state=state)
        with self.assertRaises(ValueError):  # refused before it is sent: not an RGB image
            self.client.infer(images={"agentview": np.zeros((64, 64), np.uint8), "wrist": images["wrist"]},
                              instruction=INSTRUCTION, state=state)
        # the client still works
        self.assertEqual(self.client.infer(images=images, instruction=INSTRUCTION, state=state).status, "OK")

    def test_threads_wait_concurrently_and_get_their_own_replies(self):
        want = {}
        for seed in range(4):
            images, state = observation(10 + seed)
            want[seed] = self.client.infer(images=images, instruction=INSTRUCTION, state=state, seed=seed).actions
        got, errors = {}, []
        def robot(seed):
            try:
                images, state = observation(10 + seed)
                got[seed] = [self.client.infer(images=images, instruction=INSTRUCTION, state=state, seed=seed).actions
                             for _ in range(3)]
            except Exception as e:  # noqa: BLE001 - reported by the assertion below
                errors.append(e)
        ticks = []
        ticker = threading.Thread(target=lambda: [ticks.append(time.sleep(0.005)) for _ in range(40)])
        threads = [threading.Thread(target=robot, args=(s,)) for s in range(4)]
        ticker.start()
        for t in threads:
            t.start()
        for t in threads + [ticker]:
            t.join(60)
        self.assertEqual(errors, [])
        for seed in range(4):
            for actions in got[seed]:
                np.testing.assert_allclose(actions, want[seed], atol=1e-4)
        self.assertEqual(len(ticks), 40)  # a pure-Python thread ran while the others waited in infer

    def test_broker_hands_out_the_chunk_in_order(self):
        images, state = observation(5)
        chunk = self.client.infer(images=images, instruction=INSTRUCTION, state=state, seed=7).actions
        broker = lit_serve.ActionBroker(self.client, replan_threshold=0.0, blend=False)
        for k in range(3):
            a = broker.next(images=images, instruction=INSTRUCTION, state=state, seed=7, wait_s=10.0)
            self.assertIsNotNone(a, broker.last_error)
            np.testing.assert_allclose(a, chunk[k], atol=1e-4)
        self.assertEqual(broker.tick, 3)


if __name__ == "__main__":
    unittest.main(argv=[sys.argv[0], "-v"])
