<?xml version="1.0" encoding="UTF-8"?>
<!DOCTYPE topology SYSTEM "hwloc2.dtd">
<topology version="2.0">
  <object type="Machine" os_index="0" cpuset="0x000000ff" complete_cpuset="0x000000ff" allowed_cpuset="0x000000ff" nodeset="0x00000001" complete_nodeset="0x00000001" allowed_nodeset="0x00000001" gp_index="1">
    <info name="HostName" value="ud9"/>
    <object type="Package" os_index="0" cpuset="0x000000ff" complete_cpuset="0x000000ff" nodeset="0x00000001" complete_nodeset="0x00000001" gp_index="2">
      <object type="NUMANode" os_index="0" cpuset="0x000000ff" complete_cpuset="0x000000ff" nodeset="0x00000001" complete_nodeset="0x00000001" gp_index="3" local_memory="12884901888"/>
      <object type="Core" os_index="0" cpuset="0x00000001" complete_cpuset="0x00000001" nodeset="0x00000001" complete_nodeset="0x00000001" gp_index="4">
        <object type="PU" os_index="0" cpuset="0x00000001" complete_cpuset="0x00000001" nodeset="0x00000001" complete_nodeset="0x00000001" gp_index="5"/>
      </object>
      <object type="Core" os_index="1" cpuset="0x00000002" complete_cpuset="0x00000002" nodeset="0x00000001" complete_nodeset="0x00000001" gp_index="6">
        <object type="PU" os_index="1" cpuset="0x00000002" complete_cpuset="0x00000002" nodeset="0x00000001" complete_nodeset="0x00000001" gp_index="7"/>
      </object>
      <object type="Core" os_index="2" cpuset="0x00000004" complete_cpuset="0x00000004" nodeset="0x00000001" complete_nodeset="0x00000001" gp_index="8">
        <object type="PU" os_index="2" cpuset="0x00000004" complete_cpuset="0x00000004" nodeset="0x00000001" complete_nodeset="0x00000001" gp_index="9"/>
      </object>
      <object type="Core" os_index="3" cpuset="0x00000008" complete_cpuset="0x00000008" nodeset="0x00000001" complete_nodeset="0x00000001" gp_index="10">
        <object type="PU" os_index="3" cpuset="0x00000008" complete_cpuset="0x00000008" nodeset="0x00000001" complete_nodeset="0x00000001" gp_index="11"/>
      </object>
      <object type="Core" os_index="4" cpuset="0x00000010" complete_cpuset="0x00000010" nodeset="0x00000001" complete_nodeset="0x00000001" gp_index="12">
        <object type="PU" os_index="4" cpuset="0x00000010" complete_cpuset="0x00000010" nodeset="0x00000001" complete_nodeset="0x00000001" gp_index="13"/>
      </object>
      <object type="Core" os_index="5" cpuset="0x00000020" complete_cpuset="0x00000020" nodeset="0x00000001" complete_nodeset="0x00000001" gp_index="14">
        <object type="PU" os_index="5" cpuset="0x00000020" complete_cpuset="0x00000020" nodeset="0x00000001" complete_nodeset="0x00000001" gp_index="15"/>
      </object>
      <object type="Core" os_index="6" cpuset="0x00000040" complete_cpuset="0x00000040" nodeset="0x00000001" complete_nodeset="0x00000001" gp_index="16">
        <object type="PU" os_index="6" cpuset="0x00000040" complete_cpuset="0x00000040" nodeset="0x00000001" complete_nodeset="0x00000001" gp_index="17"/>
      </object>
      <object type="Core" os_index="7" cpuset="0x00000080" complete_cpuset="0x00000080" nodeset="0x00000001" complete_nodeset="0x00000001" gp_index="18">
        <object type="PU" os_index="7" cpuset="0x00000080" complete_cpuset="0x00000080" nodeset="0x00000001" complete_nodeset="0x00000001" gp_index="19"/>
      </object>
      <object type="Bridge" gp_index="32" bridge_type="0-1" depth="0" bridge_pci="0000:[00-08]">
        <object type="Bridge" gp_index="25" bridge_type="1-1" depth="1" bridge_pci="0000:[01-04]" pci_busid="0000:00:01.0" pci_type="0604 [8086:3408] [0000:0000] 00" pci_link_speed="8.000000">
          <object type="Bridge" gp_index="24" bridge_type="1-1" depth="2" bridge_pci="0000:[02-04]" pci_busid="0000:01:00.0" pci_type="0604 [10de:05b1] [0000:0000] 00" pci_link_speed="8.000000">
            <object type="Bridge" gp_index="21" bridge_type="1-1" depth="3" bridge_pci="0000:[03-03]" pci_busid="0000:02:08.0" pci_type="0604 [10de:05b1] [0000:0000] 00" pci_link_speed="8.000000">
              <object type="PCIDev" gp_index="20" pci_busid="0000:03:00.0" pci_type="0300 [10de:06c0] [10de:075f] a1" pci_link_speed="8.000000">
                <info name="PCIDevice" value="GeForce GTX 480"/>
              </object>
            </object>
            <object type="Bridge" gp_index="23" bridge_type="1-1" depth="3" bridge_pci="0000:[04-04]" pci_busid="0000:02:09.0" pci_type="0604 [10de:05b1] [0000:0000] 00" pci_link_speed="8.000000">
              <object type="PCIDev" gp_index="22" pci_busid="0000:04:00.0" pci_type="0300 [10de:06c0] [10de:075f] a1" pci_link_speed="8.000000">
                <info name="PCIDevice" value="GeForce GTX 480"/>
              </object>
            </object>
          </object>
        </object>
        <object type="Bridge" gp_index="31" bridge_type="1-1" depth="1" bridge_pci="0000:[05-08]" pci_busid="0000:00:02.0" pci_type="0604 [8086:3408] [0000:0000] 00" pci_link_speed="8.000000">
          <object type="Bridge" gp_index="30" bridge_type="1-1" depth="2" bridge_pci="0000:[06-08]" pci_busid="0000:05:00.0" pci_type="0604 [10de:05b1] [0000:0000] 00" pci_link_speed="8.000000">
            <object type="Bridge" gp_index="27" bridge_type="1-1" depth="3" bridge_pci="0000:[07-07]" pci_busid="0000:06:08.0" pci_type="0604 [10de:05b1] [0000:0000] 00" pci_link_speed="8.000000">
              <object type="PCIDev" gp_index="26" pci_busid="0000:07:00.0" pci_type="0300 [10de:06c0] [10de:075f] a1" pci_link_speed="8.000000">
                <info name="PCIDevice" value="GeForce GTX 480"/>
              </object>
            </object>
            <object type="Bridge" gp_index="29" bridge_type="1-1" depth="3" bridge_pci="0000:[08-08]" pci_busid="0000:06:09.0" pci_type="0604 [10de:05b1] [0000:0000] 00" pci_link_speed="8.000000">
              <object type="PCIDev" gp_index="28" pci_busid="0000:08:00.0" pci_type="0300 [10de:06c0] [10de:075f] a1" pci_link_speed="8.000000">
                <info name="PCIDevice" value="GeForce GTX 480"/>
              </object>
            </object>
          </object>
        </object>
      </object>
    </object>
  </object>
</topology>
