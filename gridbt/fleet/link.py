"""The vehicle's MQTT link (paho-mqtt 2.x): connect with the `connection` last will
(CONNECTIONBROKEN, 3.0 CONNECTION_BROKEN; QoS 1, retained), ONLINE once connected, OFFLINE
before a clean close; JSON out with headers, `order` / `instantActions` in."""

from __future__ import annotations

import json
import queue
import threading
from collections.abc import Callable
from typing import Any

from gridbt.errors import GridbtError, InputError
from gridbt.fleet.topics import SUBSCRIBED, Identity

#: one message in: (topic name, payload) or (topic name, None) when it is not JSON
Inbound = tuple[str, dict[str, Any] | None, str]


class LinkError(GridbtError):
    """The broker cannot be reached or refused the vehicle."""


def _client_module() -> Any:
    try:
        import paho.mqtt.client as mqtt
    except ImportError:
        raise InputError("gridbt agv needs paho-mqtt: pip install 'gridbt[vda5050]'") from None
    return mqtt


class Link:
    """One MQTT session of one vehicle. Inbound messages are put on `inbox` (read by the
    vehicle's own thread, so all order logic runs in one thread); `publish` may be called
    from any thread. `sent` (optional) sees every message published, for tests and the
    benchmark."""

    def __init__(self, ident: Identity, host: str, port: int,
                 sent: Callable[[str, dict[str, Any]], None] | None = None) -> None:
        self.ident = ident
        self.host, self.port = host, port
        self.inbox: queue.Queue[Inbound] = queue.Queue()
        self.sent = sent
        self._connected = threading.Event()
        #: set whenever a message is put on the inbox (wakes the vehicle's idle wait)
        self.arrived = threading.Event()
        self._client: Any = None
        self._lock = threading.Lock()

    @property
    def broken_word(self) -> str:
        return "CONNECTION_BROKEN" if self.ident.major >= 3 else "CONNECTIONBROKEN"

    def connection(self, word: str) -> dict[str, Any]:
        return {**self.ident.header("connection"), "connectionState": word}

    def open(self, timeout_s: float = 5.0) -> None:
        """Connect (the last will set first), subscribe, publish ONLINE (retained)."""
        mqtt = _client_module()
        client = mqtt.Client(mqtt.CallbackAPIVersion.VERSION2,
                             client_id=f"{self.ident.manufacturer}-{self.ident.serial_number}",
                             protocol=mqtt.MQTTv311)
        will = self.connection(self.broken_word)
        client.will_set(self.ident.topic("connection"), json.dumps(will), qos=1, retain=True)
        client.on_connect = self._on_connect
        client.on_subscribe = self._on_subscribe
        client.on_message = self._on_message
        self._client = client
        try:
            client.connect(self.host, self.port, keepalive=15)
        except OSError as exc:
            raise LinkError(f"cannot reach the MQTT broker at {self.host}:{self.port}: "
                            f"{exc.strerror or exc}") from None
        client.loop_start()
        if not self._connected.wait(timeout_s):
            self.close(clean=False)
            raise LinkError(f"the MQTT broker at {self.host}:{self.port} did not accept the "
                            f"vehicle within {timeout_s:g} s")
        self.publish("connection", self.connection("ONLINE"), retain=True, header=False)

    def _on_connect(self, client: Any, userdata: Any, flags: Any, reason: Any,
                    properties: Any) -> None:
        if getattr(reason, "is_failure", False):
            return
        client.subscribe([(self.ident.topic(name), 0) for name in SUBSCRIBED])

    def _on_subscribe(self, client: Any, userdata: Any, mid: Any, reasons: Any,
                      properties: Any) -> None:
        # ONLINE only once the broker has the subscriptions: an order sent on seeing
        # ONLINE is never lost
        self._connected.set()

    def _on_message(self, client: Any, userdata: Any, msg: Any) -> None:
        name = msg.topic.rsplit("/", 1)[-1]
        try:
            data = json.loads(msg.payload)
        except (ValueError, UnicodeDecodeError) as exc:
            self.inbox.put((name, None, f"not JSON: {exc}"))
        else:
            self.inbox.put((name, data, "") if isinstance(data, dict)
                           else (name, None, "not a JSON object"))
        self.arrived.set()

    def publish(self, name: str, body: dict[str, Any], retain: bool = False,
                header: bool = True, wait: bool = False) -> dict[str, Any]:
        """Publish `body` on topic `name` (with the next header unless it has one)."""
        message = {**self.ident.header(name), **body} if header else body
        qos = 1 if name == "connection" else 0
        with self._lock:
            if self._client is None:
                return message
            info = self._client.publish(self.ident.topic(name), json.dumps(message), qos=qos,
                                        retain=retain)
        if self.sent is not None:
            self.sent(name, message)
        if wait:
            try:
                info.wait_for_publish(timeout=3.0)
            except (RuntimeError, ValueError):
                pass
        return message

    def close(self, clean: bool = True) -> None:
        """OFFLINE (retained) and a clean disconnect (the broker then drops the will)."""
        client = self._client
        if client is None:
            return
        if clean and self._connected.is_set():
            self.publish("connection", self.connection("OFFLINE"), retain=True, header=False,
                         wait=True)
        with self._lock:
            self._client = None
        try:
            client.disconnect()
        finally:
            client.loop_stop()
