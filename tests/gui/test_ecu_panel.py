"""The ECU panel (``gui --xcp-a2l``) on the window's own SIL link, lock-step: the ECU's
measurements shown as its DAQ samples give them, a gain written and undone with both in
the log and the ECU holding each value, a bad value refused in the panel, and an ECU out of
reach refused in one line."""

from __future__ import annotations

from pathlib import Path

import pytest

from hstv_hil.cli import main
from hstv_hil.config import ConfigError
from hstv_hil.scenarios.timetable import load_scenario
from tests.gui.conftest import WindowFactory


@pytest.fixture(scope="module")
def a2l_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("a2l") / "hstv.a2l"
    assert main(["firmware", "a2l", str(path)]) == 0
    return path


def test_the_panel_shows_the_ecu_and_writes_with_undo(
    lockstep_window: WindowFactory, a2l_file: Path, qtbot: object, vehicle: object
) -> None:
    scenario = load_scenario("s-manoeuvre-steering")
    w = lockstep_window(
        link_kind="sil",
        xcp_a2l=a2l_file,
        initial=scenario.initial_state(vehicle),  # type: ignore[arg-type]
        script=scenario.driver_timeline(vehicle).truncated(500),  # type: ignore[arg-type]
    )
    panel = w.ecu_panel
    assert panel is not None and panel.master is not None
    assert "connected to 'hstv'" in panel.state.text()
    w.start()
    qtbot.waitUntil(lambda: w.session.wait_finished(0), timeout=60_000)  # type: ignore[attr-defined]
    panel.refresh()
    shown = {panel.table.item(r, 0).text(): panel.table.item(r, 1).text()
             for r in range(panel.table.rowCount())}  # fmt: skip
    assert shown["mode"] == "trn_default"  # 5 s in: the first turn (a value table's label)
    assert float(shown["k_req_1_m"]) > 0 and shown["fault"] == "none"
    assert panel.parameter.currentText() == "cfg.proportional_gain"
    before = panel.master.read("cfg.proportional_gain")[0]
    panel.value.setText(str(before * 2))
    panel.write_button.click()
    assert panel.master.read("cfg.proportional_gain") == (before * 2,)
    assert panel.log.count() == 1 and "cfg.proportional_gain" in panel.log.item(0).text()
    assert panel.undo_button.isEnabled()
    panel.undo_button.click()
    assert panel.master.read("cfg.proportional_gain") == (before,)
    assert panel.log.count() == 2 and " undo cfg.proportional_gain" in panel.log.item(0).text()
    assert not panel.undo_button.isEnabled()
    panel.value.setText("fast")
    panel.write_button.click()
    assert "not a number" in panel.current.text() and panel.log.count() == 2
    panel.parameter.setCurrentText("cfg.law")
    panel.value.setText("7")
    panel.write_button.click()
    assert "outside its limits" in panel.current.text()


def test_an_ecu_out_of_reach_is_refused_in_one_line(
    lockstep_window: WindowFactory, a2l_file: Path
) -> None:
    with pytest.raises(ConfigError, match="needs an ECU this window can reach"):
        from hstv_hil.control.controller import load_controller
        from hstv_hil.gui.window import MainWindow
        from hstv_hil.model.params import load_vehicle

        MainWindow(load_vehicle("hstv-18t"), *load_controller("paper"), link_kind="sil",
                   xcp_a2l=a2l_file)  # fmt: skip
