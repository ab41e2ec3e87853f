"""A client of openpi's WebSocket policy protocol, written from the protocol (not openpi's code), for tests.

openpi_client.WebsocketClientPolicy speaks it: connect to ws://host:port (header "Authorization: Api-Key <key>"
when a key is set), read the server's metadata (one binary msgpack frame), then for each observation send one
binary msgpack frame and read one reply; a text reply is an error. numpy arrays travel as msgpack_numpy packs
them: maps with *bytes* keys {b"__ndarray__": True, b"data": raw C-order bytes, b"dtype": "<f4", b"shape": [..]}.
Uses Debian's python3-websockets (asyncio API), python3-msgpack and python3-numpy.
"""
import msgpack
import numpy as np
import websockets


def _pack_default(obj):
    if isinstance(obj, np.ndarray):
        return {b"__ndarray__": True, b"data": obj.tobytes(), b"dtype": obj.dtype.str, b"shape": obj.shape}
    if isinstance(obj, np.generic):
        return {b"__npgeneric__": True, b"data": obj.item(), b"dtype": obj.dtype.str}
    raise TypeError(f"cannot pack {type(obj)}")


def _unpack_hook(obj):
    if b"__ndarray__" in obj:
        return np.ndarray(buffer=obj[b"data"], dtype=np.dtype(obj[b"dtype"]), shape=obj[b"shape"])
    if b"__npgeneric__" in obj:
        return np.dtype(obj[b"dtype"]).type(obj[b"data"])
    return obj


def pack(obj) -> bytes:
    return msgpack.packb(obj, default=_pack_default, use_bin_type=True)


def unpack(data: bytes):
    return msgpack.unpackb(data, object_hook=_unpack_hook, raw=False)


class ServerError(RuntimeError):
    """The server answered a frame with text: openpi's way of saying what was wrong."""


class Client:
    """One connection, one request at a time (as WebsocketClientPolicy); `await Client.connect(...)`."""

    def __init__(self, ws, metadata):
        self.ws = ws
        self.metadata = metadata

    @classmethod
    async def connect(cls, uri: str, api_key: str = None, **kw):
        headers = {"Authorization": f"Api-Key {api_key}"} if api_key else None
        ws = await websockets.connect(uri, compression=None, max_size=None, extra_headers=headers, **kw)
        first = await ws.recv()
        if isinstance(first, str):
            raise ServerError(first)
        return cls(ws, unpack(first))

    async def infer(self, obs: dict) -> dict:
        await self.ws.send(pack(obs))
        return await self.reply()

    async def reply(self) -> dict:
        r = await self.ws.recv()
        if isinstance(r, str):
            raise ServerError(r)
        return unpack(r)

    async def close(self):
        await self.ws.close()
