<?xml version="1.0" encoding="UTF-8"?>
<nodes xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance" xsi:noNamespaceSchemaLocation="http://sumo.dlr.de/xsd/nodes_file.xsd">
    <node id="start" x="0.00" y="0.00" type="dead_end"/>
    <node id="merge" x="1500.00" y="0.00" type="priority"/>
    <node id="acc_end" x="1800.00" y="0.00" type="priority"/>
    <node id="end" x="3500.00" y="0.00" type="dead_end"/>
    <node id="on_ramp_start" x="1050.00" y="-80.50" type="dead_end"/>
</nodes>
