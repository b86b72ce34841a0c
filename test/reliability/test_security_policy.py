"""
The SROS2 policy (config/sros2/policy.xml) grants exactly what the three nodes use.

The nodes run as ``bringup.launch.py sim:=true`` starts them (every one on the simulator's
clock), each in its own process; their endpoints are read from the ROS graph. A node that
opens an endpoint the policy does not grant would be refused by DDS under
ROS_SECURITY_STRATEGY=Enforce; a grant nothing uses is access nobody needs. Either fails.
The file's structure is checked against the sros2 policy format 0.2.0 (sros2's
policy.xsd: policy/enclaves/enclave[@path]/profiles/profile[@ns, @node] holding topics
(publish, subscribe), services (reply, request) and actions (call, execute), each ALLOW
or DENY).
"""

import importlib.util
import time
import xml.etree.ElementTree as ElementTree

import pytest

from ..nodes.conftest import Client, NodeProcess, ROOT

pytestmark = pytest.mark.ros
POLICY = ROOT / 'config' / 'sros2' / 'policy.xml'
NODES = {'planner_node': 'bpo_ros.nodes.planner', 'execution_node': 'bpo_ros.nodes.execution',
         'sim_robot': 'bpo_ros.nodes.sim_robot'}
#: What each list element of a profile holds and which rules it may carry.
RULES = {'topics': ('topic', {'publish': 'publish', 'subscribe': 'subscribe'}),
         'services': ('service', {'reply': 'serve', 'request': 'call'}),
         'actions': ('action', {'execute': 'action server', 'call': 'action client'})}
#: What each node logs once it has made all its endpoints. The parameter services come
#: first, with the node: planner_node then loads its map, and in the clean-clone suite its
#: other endpoints were still missing after 2 s of a stable graph.
STARTED = {'planner_node': 'ready: service compute_base_placements',
           'execution_node': 'ready: action execute_base_placements',
           'sim_robot': 'real-time factor'}
#: Grants used only where tf2_ros is importable (a ROS install; not this PyPI venv).
WITH_TF2 = {('planner_node', 'subscribe', '/tf'), ('planner_node', 'subscribe', '/tf_static')}
#: As bringup.launch.py sim:=true: planner and executor on the simulator's clock.
SIM_TIME = """
planner_node:
  ros__parameters:
    use_sim_time: true
    data_directory: '{data}'
execution_node:
  ros__parameters:
    use_sim_time: true
"""


def full_name(name: str, namespace: str, node: str) -> str:
    """Resolve a policy name as sros2 does: /absolute, ~/private, or relative to ns."""
    prefix = namespace if namespace.endswith('/') else namespace + '/'
    if name.startswith('/'):
        return name
    if name.startswith('~'):
        return prefix + node + name[1:]
    return prefix + name


def granted(policy_file) -> dict:
    """
    Read the policy: {node: {(kind, name)}} with kind publish/subscribe/serve/call.

    Actions become what ROS 2 makes of them: a server publishes feedback and status and
    serves send_goal, cancel_goal and get_result under ``<action>/_action/``; a client the
    converse.

    :raises AssertionError: the file does not follow the sros2 policy format.
    """
    root = ElementTree.parse(policy_file).getroot()
    assert root.tag == 'policy' and root.get('version') == '0.2.0', root.attrib
    assert [child.tag for child in root] == ['enclaves']
    grants = {}
    for enclave in root.find('enclaves'):
        assert enclave.tag == 'enclave' and enclave.get('path'), enclave.attrib
        assert [child.tag for child in enclave] == ['profiles']
        for profile in enclave.find('profiles'):
            assert profile.tag == 'profile', profile.tag
            namespace, node = profile.get('ns'), profile.get('node')
            assert namespace and node, profile.attrib
            assert enclave.get('path') == f'/bpo/{node}', 'one enclave per node, /bpo/<node>'
            mine = grants.setdefault(node, set())
            for rules in profile:
                assert rules.tag in RULES, rules.tag
                item, qualifiers = RULES[rules.tag]
                assert rules.attrib and set(rules.attrib) <= set(qualifiers), rules.attrib
                assert set(rules.attrib.values()) == {'ALLOW'}, 'only ALLOW rules here'
                assert len(rules) and all(e.tag == item for e in rules), rules.tag
                for element in rules:
                    name = full_name(element.text.strip(), namespace, node)
                    for qualifier in rules.attrib:
                        mine |= expand(qualifiers[qualifier], name)
    return grants


def expand(kind: str, name: str) -> set:
    if not kind.startswith('action'):
        return {(kind, name)}
    server = kind == 'action server'
    topics = {('publish' if server else 'subscribe', f'{name}/_action/{t}')
              for t in ('feedback', 'status')}
    return topics | {('serve' if server else 'call', f'{name}/_action/{s}')
                     for s in ('send_goal', 'cancel_goal', 'get_result')}


def endpoints(graph, node: str) -> set:
    """Read what ``node`` publishes, subscribes, serves and calls from the ROS graph."""
    used = set()
    for kind, read in (('publish', graph.get_publisher_names_and_types_by_node),
                       ('subscribe', graph.get_subscriber_names_and_types_by_node),
                       ('serve', graph.get_service_names_and_types_by_node),
                       ('call', graph.get_client_names_and_types_by_node)):
        used |= {(kind, name) for name, _ in read(node, '/')}
    return used


@pytest.fixture(scope='module')
def three_nodes(tmp_path_factory):
    folder = tmp_path_factory.mktemp('sros2')
    (folder / 'sim_time.yaml').write_text(SIM_TIME.format(data=folder / 'data'))
    config = ROOT / 'config'
    files = {'planner_node': [config / 'planner.yaml', config / 'washbasin.yaml',
                              folder / 'sim_time.yaml'],
             'execution_node': [config / 'execution.yaml', folder / 'sim_time.yaml'],
             'sim_robot': [config / 'sim_robot.yaml']}
    started = {name: NodeProcess(NODES[name], files[name], folder / f'{name}.log')
               for name in NODES}
    yield started
    for process in started.values():
        process.stop()


def settled_endpoints(graph, processes, timeout=180.0) -> dict:
    """
    Wait until every node is up, then until the graph stays put for 2 s; their endpoints.

    Up: the node has logged that it made its endpoints (:data:`STARTED`).
    """
    deadline = time.monotonic() + timeout
    last, since = None, time.monotonic()
    while True:
        names = {n for n, ns in graph.get_node_names_and_namespaces() if ns == '/'}
        now = {n: endpoints(graph, n) for n in NODES if n in names}
        started = all(STARTED[n] in processes[n].output() for n in NODES)
        if now != last or not started:
            last, since = now, time.monotonic()
        elif len(now) == len(NODES) and time.monotonic() - since > 2.0:
            return now
        for name, process in processes.items():
            assert process.process.poll() is None, f'{name} exited: {process.output()}'
        assert time.monotonic() < deadline, f'nodes seen: {sorted(names)}'
        time.sleep(0.5)


def test_the_policy_grants_exactly_what_each_node_uses(three_nodes):
    grants = granted(POLICY)
    assert set(grants) == set(NODES)
    tf2 = importlib.util.find_spec('tf2_ros') is not None
    client = Client('sros2_policy_probe')
    try:
        used = settled_endpoints(client.node, three_nodes)
    finally:
        client.close()
    problems = []
    for node in NODES:
        expected = {g for g in grants[node] if tf2 or (node, *g) not in WITH_TF2}
        problems += [f'{node} {kind} {name}: not granted by {POLICY.name}'
                     for kind, name in sorted(used[node] - expected)]
        problems += [f'{node} {kind} {name}: granted but unused'
                     for kind, name in sorted(expected - used[node])]
    assert not problems, '\n'.join(problems)


def test_a_policy_missing_a_grant_or_granting_too_much_is_caught(tmp_path):
    """The comparison itself: a grant taken out and one added are both seen."""
    text = POLICY.read_text()
    cut = text.replace('<topic>target_cloud</topic>', '', 1)
    extra = text.replace('<service>compute_base_placements</service>',
                         '<service>compute_base_placements</service>'
                         '<service>~/reset</service>', 1)
    (tmp_path / 'cut.xml').write_text(cut)
    (tmp_path / 'extra.xml').write_text(extra)
    whole = granted(POLICY)['planner_node']
    assert whole - granted(tmp_path / 'cut.xml')['planner_node'] == {
        ('subscribe', '/target_cloud')}
    assert granted(tmp_path / 'extra.xml')['planner_node'] - whole == {
        ('serve', '/planner_node/reset')}
    assert ('publish', '/plan_base_placements/_action/feedback') in whole
    assert ('serve', '/plan_base_placements/_action/send_goal') in whole
    (tmp_path / 'deny.xml').write_text(text.replace('publish="ALLOW"', 'publish="DENY"', 1))
    with pytest.raises(AssertionError, match='only ALLOW'):
        granted(tmp_path / 'deny.xml')
