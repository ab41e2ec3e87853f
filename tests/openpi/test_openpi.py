"""openpi clients against a real lit-server on loopback (ctest OpenpiFrontEnd; docs/serving.md, "openpi clients").

usage: test_openpi.py LIT_SERVER LIT_INFER LIT_CKPT SOURCE_DIR DOMAIN
The server runs with its WebSocket front end on a free port, an API key, a small frame bound and a repository it
watches; the reference for every chunk is lit-infer, the engine in another process.
"""
import asyncio
import os
import shutil
import socket
import struct
import subprocess
import sys
import tempfile
import time
import unittest
import urllib.request
import zlib

import numpy as np
import websockets
import websockets.exceptions

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from openpi_client import Client, ServerError, pack, unpack  # noqa: E402

SERVER, INFER, CKPT, SOURCE, DOMAIN = sys.argv[1:6]
KEY = "test-key-0d9f"
MAX_FRAME = 200_000
INSTRUCTION = "put the red cube in the bowl"


def free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def write_png(path, img):
    """an 8-bit RGB PNG, lossless, with the standard library only (lit-infer reads .png and .jpg)"""
    h, w, _ = img.shape
    rows = b"".join(b"\0" + img[y].tobytes() for y in range(h))  # filter byte 0: none

    def chunk(kind, data):
        return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))

    with open(path, "wb") as f:
        f.write(b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, 8, 2, 0, 0, 0)) +
                chunk(b"IDAT", zlib.compress(rows)) + chunk(b"IEND", b""))


def observation(rng, size, seed=None, state_dtype=np.float64):
    obs = {
        "observation/image": rng.integers(0, 256, (size, size, 3), dtype=np.uint8),
        "observation/wrist_image": rng.integers(0, 256, (size, size, 3), dtype=np.uint8),
        "observation/state": rng.uniform(-0.5, 0.5, 8).astype(state_dtype),
        "prompt": INSTRUCTION,
    }
    if seed is not None:
        obs["seed"] = seed
    return obs


class OpenpiFrontEnd(unittest.IsolatedAsyncioTestCase):
    @classmethod
    def setUpClass(cls):
        cls.dir = tempfile.mkdtemp(prefix="lit-openpi-")
        cls.repo = os.path.join(cls.dir, "repo")
        os.mkdir(cls.repo)
        cls.ckpt = {}
        for seed in (1, 2):  # two versions of one model, for the hot swap
            path = os.path.join(cls.dir, f"tiny{seed}.safetensors")
            subprocess.run([CKPT, "init", "--config", os.path.join(SOURCE, "configs/models/tiny.yaml"), "--vocab",
                            os.path.join(SOURCE, "configs/models/vocab.txt"), "--out", path, "--seed", str(seed)],
                           check=True, stdout=subprocess.DEVNULL)
            cls.ckpt[seed] = path
        shutil.copy(cls.ckpt[1], os.path.join(cls.repo, "tiny.safetensors"))
        cls.port, cls.http_port = free_port(), free_port()
        config = os.path.join(cls.dir, "server.yaml")
        with open(os.path.join(SOURCE, "configs/server.yaml")) as src, open(config, "w") as out:
            text = src.read().replace("max_frame_bytes: 16777216", f"max_frame_bytes: {MAX_FRAME}")
            out.write(text.replace("fastdds_profiles: configs/", f"fastdds_profiles: {SOURCE}/configs/")
                          .replace("cyclone_config: configs/", f"cyclone_config: {SOURCE}/configs/"))
        env = dict(os.environ, LIT_API_KEY=KEY, OMP_NUM_THREADS="1")
        cls.log = open(os.path.join(cls.dir, "server.log"), "w")
        cls.server = subprocess.Popen(
            [SERVER, "--config", config, "--domain", DOMAIN, "--repository", cls.repo, "--watch", "--http-port", str(cls.http_port),
             "--websocket-port", str(cls.port), "--max-queue-delay-us", "2000", "--threads", "1",
             "--log-level", "info",
             # the chunks are compared with the engine's fp32 ones; the shipped auto serves bf16 where the CPU has it
             "--set", "models.precision=fp32"], env=env, stdout=cls.log, stderr=subprocess.STDOUT)
        cls.uri = f"ws://127.0.0.1:{cls.port}"
        deadline = time.time() + 30
        while True:  # up once /healthz answers
            try:
                with urllib.request.urlopen(f"http://127.0.0.1:{cls.port}/healthz", timeout=1) as r:
                    cls.health = (r.status, r.read())
                break
            except OSError:
                if cls.server.poll() is not None or time.time() > deadline:
                    raise RuntimeError("lit-server did not come up: " + open(cls.log.name).read())
                time.sleep(0.1)

    @classmethod
    def tearDownClass(cls):
        cls.server.terminate()
        code = cls.server.wait(timeout=30)
        cls.log.close()
        if code != 0:
            print(open(cls.log.name).read(), file=sys.stderr)
        shutil.rmtree(cls.dir)
        assert code == 0, f"lit-server exited {code}"

    async def client(self, path=""):
        return await Client.connect(self.uri + path, api_key=KEY)

    def reference(self, obs, checkpoint):
        """the chunk lit-infer computes in its own process for the same observation and seed"""
        a, w = os.path.join(self.dir, "a.png"), os.path.join(self.dir, "w.png")
        write_png(a, obs["observation/image"])
        write_png(w, obs["observation/wrist_image"])
        out = subprocess.run([INFER, "--checkpoint", checkpoint, "--image", f"agentview={a}", "--image", f"wrist={w}",
                              "--instruction", obs["prompt"], "--state",
                              ",".join(repr(float(x)) for x in obs["observation/state"]), "--seed", str(obs["seed"]),
                              "--threads", "1"], check=True, capture_output=True, text=True).stdout
        rows = [line.split("=")[1].split() for line in out.splitlines() if line.strip().startswith("a[")]
        return np.array(rows, dtype=np.float64)

    def test_healthz_answers_as_openpi(self):
        self.assertEqual(self.health, (200, b"OK\n"))

    async def test_metadata_comes_first(self):
        c = await self.client()
        m = c.metadata
        self.assertEqual(m["server"], "lit-serve")
        self.assertEqual(m["model"], "tiny")
        self.assertEqual(m["cameras"], ["agentview", "wrist"])
        self.assertEqual(m["keys"]["observation/image"], "image:agentview")
        self.assertEqual(m["keys"]["prompt"], "instruction")
        self.assertGreater(m["action_horizon"], 0)
        await c.close()

    async def test_api_key_is_checked_before_any_work(self):
        for key in ("wrong-key", None):
            with self.assertRaises(websockets.exceptions.InvalidStatusCode) as e:
                await Client.connect(self.uri, api_key=key)
            self.assertEqual(e.exception.status_code, 401)

    async def test_unknown_model_path_is_refused(self):
        with self.assertRaises(websockets.exceptions.InvalidStatusCode) as e:
            await self.client("/no-such-model")
        self.assertEqual(e.exception.status_code, 404)

    async def test_chunk_equals_the_engine_for_the_same_observation_and_seed(self):
        c = await self.client("/tiny")
        rng = np.random.default_rng(5)
        size = c.metadata["image_size"]
        for seed, side, dtype in ((7, size, np.float64), (8, 2 * size + 3, np.float32)):  # resized as the engine does
            obs = observation(rng, side, seed=seed, state_dtype=dtype)
            got = await c.infer(obs)
            want = self.reference(obs, os.path.join(self.repo, "tiny.safetensors"))
            self.assertEqual(got["actions"].dtype, np.float32)
            self.assertEqual(got["actions"].shape, (c.metadata["action_horizon"], c.metadata["action_dim"]))
            np.testing.assert_allclose(got["actions"], want, atol=2e-4)  # lit-infer prints 4 decimals
            self.assertIn("infer_ms", got["server_timing"])
            self.assertIn("infer_ms", got["policy_timing"])
            # openpi's ALOHA example sends (3, H, W): the same image, the same chunk
            chw = dict(obs)
            for k in ("observation/image", "observation/wrist_image"):
                chw[k] = np.ascontiguousarray(obs[k].transpose(2, 0, 1))
            np.testing.assert_array_equal((await c.infer(chw))["actions"], got["actions"])
        # without a seed, as openpi clients send it, each request draws fresh noise
        obs = observation(rng, size)
        a, b = (await c.infer(obs))["actions"], (await c.infer(obs))["actions"]
        self.assertFalse(np.array_equal(a, b))
        self.assertIn("prev_total_ms", (await c.infer(obs))["server_timing"])
        await c.close()

    def invalid_argument_replies(self):
        """lit_requests_total{model="tiny", status="INVALID_ARGUMENT"} from the server's /metrics"""
        with urllib.request.urlopen(f"http://127.0.0.1:{self.http_port}/metrics", timeout=5) as r:
            text = r.read().decode()
        return sum(float(line.rsplit(" ", 1)[1]) for line in text.splitlines()
                   if line.startswith("lit_requests_total{") and 'model="tiny"' in line
                   and 'status="INVALID_ARGUMENT"' in line)

    async def test_bad_frames_get_text_errors_and_the_connection_goes_on(self):
        before = self.invalid_argument_replies()
        c = await self.client()
        rng = np.random.default_rng(6)
        size = c.metadata["image_size"]
        good = observation(rng, size, seed=3)
        want = (await c.infer(good))["actions"]
        wrong_key = {k.replace("observation/image", "observation/img"): v for k, v in good.items()}
        float_image = dict(good, **{"observation/image": good["observation/image"].astype(np.float32)})
        short_state = dict(good, **{"observation/state": good["observation/state"][:5]})
        cases = [
            (b"\xc1\xff not msgpack", "not a msgpack frame"),
            (pack([1, 2, 3]), "must be a msgpack map"),
            (pack({"unrelated": 1}), "none of the keys"),
            (pack(wrong_key), "agentview"),  # the camera the model needs is missing: named
            (pack(float_image), "must be uint8"),
            (pack(short_state), "state"),
            (pack(dict(good, **{"observation/state": {b"__ndarray__": True, b"data": b"\0" * 7, b"dtype": "<f8",
                                                      b"shape": [8]}})), "data bytes"),
        ]
        for frame, says in cases:
            await c.ws.send(frame)
            with self.assertRaises(ServerError) as e:
                await c.reply()
            self.assertIn(says, str(e.exception))
            self.assertIn("INVALID_ARGUMENT", str(e.exception))
        await c.ws.send("a text frame")
        with self.assertRaises(ServerError):
            await c.reply()
        np.testing.assert_array_equal((await c.infer(good))["actions"], want)  # still served, same chunk
        await c.close()
        # every error frame is counted, the ones that never decoded into a request too
        self.assertEqual(self.invalid_argument_replies() - before, len(cases) + 1)

    async def test_episode_controls_are_acknowledged(self):
        c = await self.client()
        self.assertEqual(await c.infer({"__ctrl__": "episode_start", "__task__": "t"}), {"__ack__": "episode_start"})
        self.assertEqual(await c.infer({"__ctrl__": "episode_end", "__success__": True}), {"__ack__": "episode_end"})
        await c.close()

    async def test_oversized_frame_closes_only_its_connection(self):
        a, b = await self.client(), await self.client()
        rng = np.random.default_rng(7)
        big = observation(rng, 300, seed=1)  # 2 x 270 KB > MAX_FRAME
        await a.ws.send(pack(big))
        with self.assertRaises(websockets.exceptions.ConnectionClosed) as e:
            await a.reply()
        self.assertEqual(e.exception.code, 1009)
        r = await b.infer(observation(rng, b.metadata["image_size"], seed=1))
        self.assertEqual(r["actions"].shape[1], b.metadata["action_dim"])
        await b.close()

    async def test_sixteen_clients_are_batched_together(self):
        clients = [await self.client() for _ in range(16)]
        size = clients[0].metadata["image_size"]
        batches = []

        async def run(c, k):
            rng = np.random.default_rng(100 + k)
            for i in range(8):
                r = await c.infer(observation(rng, size, seed=i))
                batches.append(r["server_timing"]["batch_size"])

        await asyncio.gather(*(run(c, k) for k, c in enumerate(clients)))
        self.assertEqual(len(batches), 128)
        self.assertGreater(np.mean(batches), 1.5, f"batch sizes {sorted(batches)}")
        for c in clients:
            await c.close()

    async def test_hot_swap_under_load_loses_nothing(self):
        versions, replies, failures, stop = [], [], [], asyncio.Event()

        async def robot(k):
            c = await self.client()
            rng = np.random.default_rng(200 + k)
            size = c.metadata["image_size"]
            i = 0
            while not stop.is_set():
                obs = observation(rng, size, seed=1000 * k + i)
                i += 1
                try:
                    reply = await c.infer(obs)
                    versions.append(reply["version"])
                    replies.append((obs, reply))
                except Exception as e:  # any failure counts
                    failures.append(repr(e))
            await c.close()

        robots = [asyncio.create_task(robot(k)) for k in range(8)]
        await asyncio.sleep(1.0)
        old = set(versions)
        staged = os.path.join(self.repo, ".tiny.safetensors.new")
        shutil.copy(self.ckpt[2], staged)
        os.replace(staged, os.path.join(self.repo, "tiny.safetensors"))  # atomic, as the docs ask
        deadline = time.time() + 20
        while len(set(versions) - old) == 0 and time.time() < deadline:
            await asyncio.sleep(0.1)
        await asyncio.sleep(0.5)
        stop.set()
        await asyncio.gather(*robots)
        self.assertEqual(failures, [])
        self.assertEqual(len(old), 1)
        self.assertEqual(len(set(versions)), 2, "the swap was never seen")
        n = len(versions)
        self.assertGreater(n, 50)
        # each reply carries its version's own chunk, not the old one's nor zeros: the last two before the swap and
        # the first two after it against lit-infer on each checkpoint
        (before,) = old
        (after,) = set(versions) - old
        old_replies = [x for x in replies if x[1]["version"] == before]
        new_replies = [x for x in replies if x[1]["version"] == after]
        for checkpoint, picked in ((self.ckpt[1], old_replies[-2:]), (self.ckpt[2], new_replies[:2])):
            for obs, reply in picked:
                np.testing.assert_allclose(reply["actions"], self.reference(obs, checkpoint), atol=2e-4)
        shutil.copy(self.ckpt[1], staged)  # back, for the other tests
        os.replace(staged, os.path.join(self.repo, "tiny.safetensors"))
        time.sleep(1.5)


if __name__ == "__main__":
    unittest.main(argv=[sys.argv[0], "-v"])
