<?xml version="1.0" encoding="UTF-8"?>
<!DOCTYPE topology SYSTEM "hwloc2.dtd">
<topology version="2.0">
  <object type="Machine" os_index="0" cpuset="0x0000ffff" complete_cpuset="0x0000ffff" allowed_cpuset="0x0000ffff" nodeset="0x00000003" complete_nodeset="0x00000003" allowed_nodeset="0x00000003" gp_index="1">
    <info name="HostName" value="pcie8"/>
    <object type="Package" os_index="0" cpuset="0x000000ff" complete_cpuset="0x000000ff" nodeset="0x00000001" complete_nodeset="0x00000001" gp_index="2">
      <object type="NUMANode" os_index="0" cpuset="0x000000ff" complete_cpuset="0x000000ff" nodeset="0x00000001" complete_nodeset="0x00000001" gp_index="3" local_memory="103079215104"/>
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
      <object type="Bridge" gp_index="26" bridge_type="0-1" depth="0" bridge_pci="0000:[00-04]">
        <object type="Bridge" gp_index="25" bridge_type="1-1" depth="1" bridge_pci="0000:[01-04]" pci_busid="0000:00:01.0" pci_type="0604 [8086:2030] [0000:0000] 00" pci_link_speed="15.750000">
          <object type="Bridge" gp_index="24" bridge_type="1-1" depth="2" bridge_pci="0000:[02-04]" pci_busid="0000:01:00.0" pci_type="0604 [10b5:9797] [0000:0000] 00" pci_link_speed="15.750000">
            <object type="Bridge" gp_index="21" bridge_type="1-1" depth="3" bridge_pci="0000:[03-03]" pci_busid="0000:02:08.0" pci_type="0604 [10b5:9797] [0000:0000] 00" pci_link_speed="15.750000">
              <object type="PCIDev" gp_index="20" pci_busid="0000:03:00.0" pci_type="0302 [10de:1db4] [10de:1214] a1" pci_link_speed="15.750000">
                <info name="PCIDevice" value="Tesla V100-PCIE-32GB"/>
              </object>
            </object>
            <object type="Bridge" gp_index="23" bridge_type="1-1" depth="3" bridge_pci="0000:[04-04]" pci_busid="0000:02:09.0" pci_type="0604 [10b5:9797] [0000:0000] 00" pci_link_speed="15.750000">
              <object type="PCIDev" gp_index="22" pci_busid="0000:04:00.0" pci_type="0302 [10de:1db4] [10de:1214] a1" pci_link_speed="15.750000">
                <info name="PCIDevice" value="Tesla V100-PCIE-32GB"/>
              </object>
            </object>
          </object>
        </object>
      </object>
      <object type="Bridge" gp_index="33" bridge_type="0-1" depth="0" bridge_pci="0000:[05-09]">
        <object type="Bridge" gp_index="32" bridge_type="1-1" depth="1" bridge_pci="0000:[06-09]" pci_busid="0000:05:01.0" pci_type="0604 [8086:2030] [0000:0000] 00" pci_link_speed="15.750000">
          <object type="Bridge" gp_index="31" bridge_type="1-1" depth="2" bridge_pci="0000:[07-09]" pci_busid="0000:06:00.0" pci_type="0604 [10b5:9797] [0000:0000] 00" pci_link_speed="15.750000">
            <object type="Bridge" gp_index="28" bridge_type="1-1" depth="3" bridge_pci="0000:[08-08]" pci_busid="0000:07:08.0" pci_type="0604 [10b5:9797] [0000:0000] 00" pci_link_speed="15.750000">
              <object type="PCIDev" gp_index="27" pci_busid="0000:08:00.0" pci_type="0302 [10de:1db4] [10de:1214] a1" pci_link_speed="15.750000">
                <info name="PCIDevice" value="Tesla V100-PCIE-32GB"/>
              </object>
            </object>
            <object type="Bridge" gp_index="30" bridge_type="1-1" depth="3" bridge_pci="0000:[09-09]" pci_busid="0000:07:09.0" pci_type="0604 [10b5:9797] [0000:0000] 00" pci_link_speed="15.750000">
              <object type="PCIDev" gp_index="29" pci_busid="0000:09:00.0" pci_type="0302 [10de:1db4] [10de:1214] a1" pci_link_speed="15.750000">
                <info name="PCIDevice" value="Tesla V100-PCIE-32GB"/>
              </object>
            </object>
          </object>
        </object>
      </object>
    </object>
    <object type="Package" os_index="1" cpuset="0x0000ff00" complete_cpuset="0x0000ff00" nodeset="0x00000002" complete_nodeset="0x00000002" gp_index="34">
      <object type="NUMANode" os_index="1" cpuset="0x0000ff00" complete_cpuset="0x0000ff00" nodeset="0x00000002" complete_nodeset="0x00000002" gp_index="35" local_memory="103079215104"/>
      <object type="Core" os_index="8" cpuset="0x00000100" complete_cpuset="0x00000100" nodeset="0x00000002" complete_nodeset="0x00000002" gp_index="36">
        <object type="PU" os_index="8" cpuset="0x00000100" complete_cpuset="0x00000100" nodeset="0x00000002" complete_nodeset="0x00000002" gp_index="37"/>
      </object>
      <object type="Core" os_index="9" cpuset="0x00000200" complete_cpuset="0x00000200" nodeset="0x00000002" complete_nodeset="0x00000002" gp_index="38">
        <object type="PU" os_index="9" cpuset="0x00000200" complete_cpuset="0x00000200" nodeset="0x00000002" complete_nodeset="0x00000002" gp_index="39"/>
      </object>
      <object type="Core" os_index="10" cpuset="0x00000400" complete_cpuset="0x00000400" nodeset="0x00000002" complete_nodeset="0x00000002" gp_index="40">
        <object type="PU" os_index="10" cpuset="0x00000400" complete_cpuset="0x00000400" nodeset="0x00000002" complete_nodeset="0x00000002" gp_index="41"/>
      </object>
      <object type="Core" os_index="11" cpuset="0x00000800" complete_cpuset="0x00000800" nodeset="0x00000002" complete_nodeset="0x00000002" gp_index="42">
        <object type="PU" os_index="11" cpuset="0x00000800" complete_cpuset="0x00000800" nodeset="0x00000002" complete_nodeset="0x00000002" gp_index="43"/>
      </object>
      <object type="Core" os_index="12" cpuset="0x00001000" complete_cpuset="0x00001000" nodeset="0x00000002" complete_nodeset="0x00000002" gp_index="44">
        <object type="PU" os_index="12" cpuset="0x00001000" complete_cpuset="0x00001000" nodeset="0x00000002" complete_nodeset="0x00000002" gp_index="45"/>
      </object>
      <object type="Core" os_index="13" cpuset="0x00002000" complete_cpuset="0x00002000" nodeset="0x00000002" complete_nodeset="0x00000002" gp_index="46">
        <object type="PU" os_index="13" cpuset="0x00002000" complete_cpuset="0x00002000" nodeset="0x00000002" complete_nodeset="0x00000002" gp_index="47"/>
      </object>
      <object type="Core" os_index="14" cpuset="0x00004000" complete_cpuset="0x00004000" nodeset="0x00000002" complete_nodeset="0x00000002" gp_index="48">
        <object type="PU" os_index="14" cpuset="0x00004000" complete_cpuset="0x00004000" nodeset="0x00000002" complete_nodeset="0x00000002" gp_index="49"/>
      </object>
      <object type="Core" os_index="15" cpuset="0x00008000" complete_cpuset="0x00008000" nodeset="0x00000002" complete_nodeset="0x00000002" gp_index="50">
        <object type="PU" os_index="15" cpuset="0x00008000" complete_cpuset="0x00008000" nodeset="0x00000002" complete_nodeset="0x00000002" gp_index="51"/>
      </object>
      <object type="Bridge" gp_index="58" bridge_type="0-1" depth="0" bridge_pci="0000:[0a-0e]">
        <object type="Bridge" gp_index="57" bridge_type="1-1" depth="1" bridge_pci="0000:[0b-0e]" pci_busid="0000:0a:01.0" pci_type="0604 [8086:2030] [0000:0000] 00" pci_link_speed="15.750000">
          <object type="Bridge" gp_index="56" bridge_type="1-1" depth="2" bridge_pci="0000:[0c-0e]" pci_busid="0000:0b:00.0" pci_type="0604 [10b5:9797] [0000:0000] 00" pci_link_speed="15.750000">
            <object type="Bridge" gp_index="53" bridge_type="1-1" depth="3" bridge_pci="0000:[0d-0d]" pci_busid="0000:0c:08.0" pci_type="0604 [10b5:9797] [0000:0000] 00" pci_link_speed="15.750000">
              <object type="PCIDev" gp_index="52" pci_busid="0000:0d:00.0" pci_type="0302 [10de:1db4] [10de:1214] a1" pci_link_speed="15.750000">
                <info name="PCIDevice" value="Tesla V100-PCIE-32GB"/>
              </object>
            </object>
            <object type="Bridge" gp_index="55" bridge_type="1-1" depth="3" bridge_pci="0000:[0e-0e]" pci_busid="0000:0c:09.0" pci_type="0604 [10b5:9797] [0000:0000] 00" pci_link_speed="15.750000">
              <object type="PCIDev" gp_index="54" pci_busid="0000:0e:00.0" pci_type="0302 [10de:1db4] [10de:1214] a1" pci_link_speed="15.750000">
                <info name="PCIDevice" value="Tesla V100-PCIE-32GB"/>
              </object>
            </object>
          </object>
        </object>
      </object>
      <object type="Bridge" gp_index="65" bridge_type="0-1" depth="0" bridge_pci="0000:[0f-13]">
        <object type="Bridge" gp_index="64" bridge_type="1-1" depth="1" bridge_pci="0000:[10-13]" pci_busid="0000:0f:01.0" pci_type="0604 [8086:2030] [0000:0000] 00" pci_link_speed="15.750000">
          <object type="Bridge" gp_index="63" bridge_type="1-1" depth="2" bridge_pci="0000:[11-13]" pci_busid="0000:10:00.0" pci_type="0604 [10b5:9797] [0000:0000] 00" pci_link_speed="15.750000">
            <object type="Bridge" gp_index="60" bridge_type="1-1" depth="3" bridge_pci="0000:[12-12]" pci_busid="0000:11:08.0" pci_type="0604 [10b5:9797] [0000:0000] 00" pci_link_speed="15.750000">
              <object type="PCIDev" gp_index="59" pci_busid="0000:12:00.0" pci_type="0302 [10de:1db4] [10de:1214] a1" pci_link_speed="15.750000">
                <info name="PCIDevice" value="Tesla V100-PCIE-32GB"/>
              </object>
            </object>
            <object type="Bridge" gp_index="62" bridge_type="1-1" depth="3" bridge_pci="0000:[13-13]" pci_busid="0000:11:09.0" pci_type="0604 [10b5:9797] [0000:0000] 00" pci_link_speed="15.750000">
              <object type="PCIDev" gp_index="61" pci_busid="0000:13:00.0" pci_type="0302 [10de:1db4] [10de:1214] a1" pci_link_speed="15.750000">
                <info name="PCIDevice" value="Tesla V100-PCIE-32GB"/>
              </object>
            </object>
          </object>
        </object>
      </object>
    </object>
  </object>
</topology>
