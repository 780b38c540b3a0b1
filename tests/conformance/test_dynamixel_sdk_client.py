"""Conformance: ROBOTIS' own dynamixel-sdk (a client we did not write) drives our RX-24F
chain emulator over its real pty, through the SDK's PortHandler (pyserial) and Protocol 1.0
PacketHandler. A codec bug shared by our bus client and our emulator cannot pass here."""

from __future__ import annotations

import pytest

import dynamixel_sdk as dxl  # the test extra declares it

from hil_fixtures.waiting import wait_for

COMM_SUCCESS = dxl.COMM_SUCCESS
BAUD = 1_000_000
GOAL, PRESENT, TORQUE, LED, SRL = 30, 36, 24, 25, 16  # RX-24F control table addresses


@pytest.fixture
def sdk(dynamixel_chain, monkeypatch):
    # the SDK waits 2 x its USB latency timer (16 ms, an FTDI setting) + 2 ms for a status: a
    # loaded CI machine can take longer to schedule the emulator's thread, so give it the
    # latency of a slow adapter (250 ms) rather than race it
    import dynamixel_sdk.port_handler as sdk_port

    monkeypatch.setattr(sdk_port, "LATENCY_TIMER", 125)
    port = dxl.PortHandler(dynamixel_chain.pty_path)
    assert port.openPort() and port.setBaudRate(BAUD)
    ph = dxl.PacketHandler(1.0)
    yield port, ph, dynamixel_chain
    port.closePort()


def test_ping_reads_the_model_number_of_each_servo(sdk):
    port, ph, _ = sdk
    for i in (1, 7, 15):
        model, result, error = ph.ping(port, i)
        assert (result, error, model) == (COMM_SUCCESS, 0, 24)  # RX-24F
    _, result, _ = ph.ping(port, 42)  # no such servo: the SDK times out, nothing else answers
    assert result == dxl.COMM_RX_TIMEOUT


def test_write_then_read_moves_the_servo(sdk):
    port, ph, chain = sdk
    assert ph.write1ByteTxRx(port, 2, TORQUE, 1)[0] == COMM_SUCCESS
    assert ph.write2ByteTxRx(port, 2, GOAL, 700) == (COMM_SUCCESS, 0)
    assert chain.servo(2).get("goal_position") == 700
    value, result, error = ph.read2ByteTxRx(port, 2, GOAL)
    assert (value, result, error) == (700, COMM_SUCCESS, 0)
    # out of range (goal > 1023): the servo sets the range bit and writes nothing
    result, error = ph.write2ByteTxRx(port, 2, GOAL, 2000)
    assert result == COMM_SUCCESS and error & 0x08
    assert chain.servo(2).get("goal_position") == 700


def test_group_sync_write_reaches_every_servo(sdk):
    port, ph, chain = sdk
    group = dxl.GroupSyncWrite(port, ph, GOAL, 2)
    for i in range(1, 6):
        assert group.addParam(i, [(500 + i) & 0xFF, (500 + i) >> 8])
    assert group.txPacket() == COMM_SUCCESS
    wait_for(lambda: [chain.servo(i).get("goal_position") for i in range(1, 6)] == [501, 502, 503, 504, 505],
             what="the sync write")
    assert all(e.reply == "none" for e in chain.log if e.name == "SYNC_WRITE")


def test_reg_write_waits_for_action(sdk):
    port, ph, chain = sdk
    assert ph.regWriteTxRx(port, 4, GOAL, 2, [0x58, 0x02])[0] == COMM_SUCCESS  # 600
    assert chain.servo(4).get("goal_position") == 512  # registered, not yet done
    assert ph.action(port, dxl.BROADCAST_ID) == COMM_SUCCESS  # broadcast: no status
    wait_for(lambda: chain.servo(4).get("goal_position") == 600, what="the action")


def test_status_return_level_one_answers_reads_only(sdk):
    port, ph, chain = sdk
    assert ph.write1ByteTxOnly(port, 5, SRL, 1) == COMM_SUCCESS
    assert ph.read1ByteTxRx(port, 5, SRL)[:2] == (1, COMM_SUCCESS)
    # a write now gets no status: the SDK's TxOnly path returns at once
    assert ph.write1ByteTxOnly(port, 5, LED, 1) == COMM_SUCCESS
    wait_for(lambda: chain.servo(5).get("led") == 1, what="the LED write")
    assert ph.read1ByteTxRx(port, 5, LED)[:2] == (1, COMM_SUCCESS)
    # a TxRx write waits for a status that does not come
    assert ph.write1ByteTxRx(port, 5, LED, 0)[0] == dxl.COMM_RX_TIMEOUT
