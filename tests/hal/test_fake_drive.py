import pytest

from hal.fake import FakeDrive
from tests.hal.drive_contract import DriveContract


class TestFakeDrive(DriveContract):
    tracking_tolerance = 1e-12

    @pytest.fixture
    def drive(self):
        d = FakeDrive()
        d.configure()
        yield d
        d.close()


def test_injected_fault_is_reported():
    with FakeDrive() as d:
        d.inject_fault("overheated")
        assert d.read().has_fault and "overheated" in d.read().all_faults()
