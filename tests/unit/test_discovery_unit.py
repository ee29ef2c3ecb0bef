"""The pure parts of discovery: addresses, paths, type names, port choice."""

from __future__ import annotations

import pytest

from conformance.openrtm.discovery import (
    COMMON_TYPE_NAME,
    MIDDLE_TYPE_NAME,
    ComponentInfo,
    DiscoveryError,
    InterfaceInfo,
    NamingAddress,
    PortInfo,
    choose_ports,
    normal_type_name,
    parse_naming,
    parse_rtc_path,
    reference_from_properties,
)


@pytest.mark.parametrize(
    "text, expected",
    [
        ("localhost", NamingAddress("localhost", 2809)),
        ("127.0.0.1:2810", NamingAddress("127.0.0.1", 2810)),
        ("[::1]:5000", NamingAddress("::1", 5000)),
        ("::1", NamingAddress("::1", 2809)),
    ],
)
def test_parse_naming(text, expected):
    assert parse_naming(text) == expected


@pytest.mark.parametrize("text", ["", "host:port", "host:0", "a:b:c", "[::1"])
def test_bad_naming_address_is_a_usage_error(text):
    with pytest.raises(DiscoveryError) as caught:
        parse_naming(text)
    assert caught.value.kind == "usage"


def test_rtc_paths_relative_and_rtshell_style():
    address, name = parse_rtc_path("vm.host_cxt/Arm0.rtc", "h:1")
    assert address == NamingAddress("h", 1)
    assert name == [("vm", "host_cxt"), ("Arm0", "rtc")]
    address, name = parse_rtc_path("/h:1/my.host.org.host_cxt/Arm0", None)
    assert address == NamingAddress("h", 1)
    assert name == [("my.host.org", "host_cxt"), ("Arm0", "rtc")]


@pytest.mark.parametrize(
    "path, naming",
    [("Arm0.rtc", None), ("/h:1/Arm0.rtc", "h:2"), ("", "h:1"), ("/h:1/", None)],
)
def test_bad_rtc_paths(path, naming):
    with pytest.raises(DiscoveryError) as caught:
        parse_rtc_path(path, naming)
    assert caught.value.kind == "usage"


def test_type_names_in_either_spelling():
    assert normal_type_name("IDL:JARA_ARM/ManipulatorCommonInterface_Common:1.0") == (
        COMMON_TYPE_NAME
    )
    assert normal_type_name("::" + MIDDLE_TYPE_NAME) == MIDDLE_TYPE_NAME


def _port(name: str, *types: str, provided: bool = True) -> PortInfo:
    interfaces = [
        InterfaceInfo(t.rsplit("_", 1)[-1].lower(), t, provided) for t in types
    ]
    return PortInfo(f"C0.{name}", name, "CorbaPort", interfaces)


def _component(*ports: PortInfo) -> ComponentInfo:
    return ComponentInfo("/h:1/C0.rtc", "C0", "T", "ACTIVE", list(ports))


def test_one_port_with_both_interfaces():
    choice = choose_ports(_component(_port("arm", COMMON_TYPE_NAME, MIDDLE_TYPE_NAME)))
    assert choice.describe() == "port arm (Common and Middle)"
    assert len(choice.ports) == 1


def test_common_only_component():
    choice = choose_ports(_component(_port("common", COMMON_TYPE_NAME)))
    assert choice.middle is None


def test_ports_are_chosen_by_type_not_name():
    choice = choose_ports(
        _component(_port("b", MIDDLE_TYPE_NAME), _port("a", COMMON_TYPE_NAME))
    )
    assert choice.describe() == "port a (Common) and port b (Middle)"


def test_required_jara_interface_is_not_a_provider():
    with pytest.raises(DiscoveryError) as caught:
        choose_ports(_component(_port("use", COMMON_TYPE_NAME, provided=False)))
    assert caught.value.kind == "no_jara_port"


def test_2012_edition_is_named():
    with pytest.raises(DiscoveryError, match="2012 edition"):
        choose_ports(_component(_port("old", "ManipulatorCommonInterface_Common")))


def test_dual_arm_pairs_by_name_and_refuses_to_guess():
    dual = _component(
        _port("rightManipCommon", COMMON_TYPE_NAME),
        _port("leftManipCommon", COMMON_TYPE_NAME),
        _port("rightManipMiddle", MIDDLE_TYPE_NAME),
        _port("leftManipMiddle", MIDDLE_TYPE_NAME),
    )
    with pytest.raises(DiscoveryError) as caught:
        choose_ports(dual)
    assert caught.value.kind == "ambiguous"
    assert "--port NAME" in caught.value.message
    choice = choose_ports(dual, "rightManipMiddle")
    assert choice.describe() == (
        "port rightManipCommon (Common) and port rightManipMiddle (Middle)"
    )
    with pytest.raises(DiscoveryError) as caught:
        choose_ports(dual, "nope")
    assert caught.value.kind == "not_found"


def test_reference_under_either_key_format():
    port = _port("manipCommon", COMMON_TYPE_NAME)
    interface = port.interfaces[0]
    old = {f"port.{COMMON_TYPE_NAME}.common": "IOR:01"}
    new = {f"C0.port.manipCommon.provided.{COMMON_TYPE_NAME}.common": "IOR:02"}
    assert reference_from_properties(old, "C0", port, interface) == "IOR:01"
    assert reference_from_properties(new, "C0", port, interface) == "IOR:02"
    assert reference_from_properties({}, "C0", port, interface) is None
