<?xml version="1.0" encoding="UTF-8"?>
<nodes xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance" xsi:noNamespaceSchemaLocation="http://sumo.dlr.de/xsd/nodes_file.xsd">
    <node id="start" x="0.00" y="0.00" type="dead_end"/>
    <node id="split" x="1074.26" y="175.74" type="priority"/>
    <node id="merge" x="1384.16" y="178.73" type="priority"/>
    <node id="acc_end" x="1620.65" y="254.05" type="priority"/>
    <node id="end" x="2525.73" y="309.06" type="dead_end"/>
    <node id="on_ramp_start" x="984.26" y="118.74" type="dead_end"/>
</nodes>
